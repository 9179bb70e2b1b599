"""The paper's shared-control experiment: a Robotic Partner learned from demonstrations of the
peg transfer, its closed loop with an unseen operator, and the report."""
