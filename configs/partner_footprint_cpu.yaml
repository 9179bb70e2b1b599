# The footprint ablation at CPU size: `fuzzyjax study configs/partner_footprint_cpu.yaml`
# (docs/partner.md, "The IT2 study"). The IT2 partner alone on the CPU protocol (configs/partner.yaml:
# 5 seeds, 8 test episodes each) at 16 demonstrations per pair, where configs/partner_study_cpu.yaml
# has the partners far from saturating, with the footprint's initial size (0: the lower and upper
# memberships start equal) and the type-reduction weights b learned or fixed at 1/2. The full
# ablation is configs/partner_footprint.yaml (GPU work).
base: configs/partner.yaml
set:
  - models=[it2pfmbl]
  - demos_per_operator=16
grid:
  - fit.clustering.uncertainty=[0.0, 0.4]
  - fit.finetune.freeze=[[], [type_reduction]]     # b learned / fixed
output: results/partner_footprint_cpu
