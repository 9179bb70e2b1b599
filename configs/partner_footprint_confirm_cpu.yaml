# A confirmatory test of the footprint ablation's lead at CPU size:
# `fuzzyjax study configs/partner_footprint_confirm_cpu.yaml` (docs/results.md). The test is fixed
# before the run: the IT2 partner with its footprint opened (initial size 0.4) against closed (0),
# b learned, at 16 demonstrations per pair on fresh seeds 5-9 (16 test episodes each); primary
# comparison: operator C's completion within the limit, McNemar's exact two-sided test on the
# pooled episodes (table study_points), at 5 %.
base: configs/partner.yaml
set:
  - models=[it2pfmbl]
  - demos_per_operator=16
  - seeds=[5, 6, 7, 8, 9]
  - episodes=16
grid:
  - fit.clustering.uncertainty=[0.0, 0.4]
output: results/partner_footprint_confirm_cpu
