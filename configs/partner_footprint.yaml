# The IT2 study, the footprint ablation: `fuzzyjax study configs/partner_footprint.yaml`
# (docs/partner.md, "The IT2 study"). The IT2 partner alone, at a demonstration count where the
# partners are far from saturating, with the footprint's initial size (0: the lower and upper
# memberships start equal) and the type-reduction weights b learned or fixed at 1/2.
base: configs/partner_full.yaml
set:
  - models=[it2pfmbl]
  - demos_per_operator=15
grid:
  - fit.clustering.uncertainty=[0.0, 0.1, 0.2, 0.4]
  - fit.finetune.freeze=[[], [type_reduction]]     # b learned / fixed
output: results/partner_footprint
