# The tracker-noise sweep of the IT2 study at 60 demonstrations per pair, CPU size:
# `fuzzyjax study configs/partner_noise_cpu.yaml` (docs/results.md). The CPU protocol
# (configs/partner.yaml) with the IT2, type-1 and T-S partners, nothing tuned, on seeds 5-9 with 16
# test episodes each, at the lowest and highest block noise of configs/partner_study.yaml (the
# default 2 mm is the 60-demonstration point of configs/partner_demos_cpu.yaml, the same episodes).
# Fixed before the run: at each noise level IT2 against type-1 on completion within the limit,
# McNemar's exact two-sided test on the pooled episodes (table study_paired), with Holm's correction
# over the two levels at 5 %. 19 minutes on a 2-core AMD EPYC.
base: configs/partner.yaml
set:
  - models=[it2pfmbl, pfmb, ts]
  - demos_per_operator=60
  - seeds=[5, 6, 7, 8, 9]
  - episodes=16
grid:
  - perception.block_noise=[0.001, 0.003]   # sigma of the tracked block centre [m]
output: results/partner_noise_cpu
