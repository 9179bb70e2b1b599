# Model comparison (paper Fig. 2b): python experiments/compare.py configs/compare.yaml
data:
  path: data/pressing.npz
  simulate: configs/pressing.yaml
  seed: 0
fraction: 0.1                      # the paper's 10/90 split
seeds: 10
models: [lkv, ts, pfmb, it2pfmbl_ls, it2pfmbl]
batch_size: auto                  # sweep points vmapped at once: from the free memory (fuzzyjax.memory); an int overrides
robustness:                        # corruption of the training forces only
  noise_std: 0.5                   # [N]
  outlier_fraction: 0.05
  outlier_scale: 10.0              # [N]
output: results/compare
fit:                               # the IT2 PFMBL config; baselines derive from it (fuzzyjax.baselines)
  clustering:
    n_rules: 6                     # fixed: the vmapped sweep needs one rule count
    fcm_m: 1.5                     # m = 2 makes FCM memberships uniform in the 9-D premise (all rules equal)
  model:
    degree: 1
    membership: gauss_std
    type_reduction: b_weighted
  lstsq:
    mode: local
  finetune:
    epochs: 40
    batch_size: 1024
    steps_per_epoch: 10
    patience: 10
