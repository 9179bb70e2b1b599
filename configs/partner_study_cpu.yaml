# The IT2 study at CPU size: `fuzzyjax study configs/partner_study_cpu.yaml` (docs/partner.md,
# "The IT2 study"). Four runs of the CPU protocol (configs/partner.yaml: IT2 against type-1, 5
# seeds, 8 test episodes each), at the fewest and at twice the default demonstrations per pair and
# at the lowest and highest tracker noise of configs/partner_study.yaml: about 40 minutes on a
# 2-core CPU. The full grid is configs/partner_study.yaml (GPU work).
base: configs/partner.yaml
grid:
  - demos_per_operator=[4, 16]
  - perception.block_noise=[0.001, 0.003]   # sigma of the tracked block centre [m]
output: results/partner_study_cpu
