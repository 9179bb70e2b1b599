# The IT2 study, demonstrations x perception noise: `fuzzyjax study configs/partner_study.yaml`
# (docs/partner.md, "The IT2 study"). Every point runs the full protocol of `base` with its IT2,
# type-1 and T-S partners, each tuned on the validation operator D; 15 points of the full protocol
# are GPU work.
base: configs/partner_full.yaml
grid:
  - demos_per_operator=[4, 8, 15, 30, 60]
  - perception.block_noise=[0.001, 0.002, 0.003]   # sigma of the tracked block centre [m]
output: results/partner_study
