# Model comparison (paper Fig. 2b): python experiments/compare.py configs/compare.yaml
data:
  path: data/pressing.npz
  simulate: configs/pressing.yaml
  seed: 0
fraction: 0.1                      # the paper's 10/90 split
seeds: 10
models: [lkv_paper, kv, hunt_crossley, ts, pfmb, t1_tuned, it2pfmbl_ls, it2pfmbl]
batch_size: auto                  # sweep points vmapped at once: from the free memory (fuzzyjax.memory); an int overrides
select:                            # each seed's settings by 3-fold CV grouped by trial inside its training trials
  folds: 3
  degrees: [0, 1]                  # polynomial models only (T-S and the linear models are degree 0)
  ridges: [1.0e-3, 1.0e-1]
  exponents: [1.0, 1.25, 1.5, 1.75, 2.0]  # hunt_crossley's pen^n
  widths: [0.5, 1.0, 2.0]          # t1_tuned's Gaussian width (clustering.spread_scale)
  # radii: subtractive-clustering radii of the fuzzy models' rule counts, each fit's count from
  # its own training samples (at most clustering.max_rules); null keeps the fixed n_rules. On
  # training trials only (pressing_small, fraction 0.5, 2 seeds) radii up to 0.6 gave max_rules
  # (12) in every fit and 0.7 / 1.0 / 1.3 gave 7-12 / 2-6 / 1-2 rules, so [0.7, 1.0, 1.3] is the
  # list to try. Each rule count compiles its own fits: it2pfmbl took 2.8x as long on the 2-core
  # CPU with that list, so it is off here (docs/results.md, "Rule counts by subtractive clustering").
  radii: null
  val_trials: 0.2                  # training trials that stop a fit early
robustness:                        # corruption of the training forces only
  noise_std: 0.5                   # [N]
  outlier_fraction: 0.05
  outlier_scale: 10.0              # [N]
output: results/compare
fit:                               # the IT2 PFMBL config; baselines derive from it (fuzzyjax.force.models)
  clustering:
    n_rules: 6                     # without select.radii; with them each fit's own count
    fcm_m: 1.5                     # m = 2 makes FCM memberships uniform in the 9-D premise (all rules equal)
  model:
    degree: 1
    membership: gauss_std
    type_reduction: b_weighted
  lstsq:
    mode: local                    # the paper's per-rule robust LS
    ridge: 1.0e-3
    degree_penalty: 0.0
    huber_delta: 1.345
  finetune:
    method: gradient               # minibatches of every parameter
    epochs: 40
    batch_size: 1024
    steps_per_epoch: 10
    patience: 10
