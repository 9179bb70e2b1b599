# Shared-control peg transfer on a CPU: `fuzzyjax partner configs/partner.yaml` (protocol: docs/partner.md).
# The protocol of configs/partner_full.yaml at a size a 2-core CPU runs in about 10 minutes: fewer
# demonstrations (a weaker partner than 60 per pair give), 4 + 8 closed-loop episodes per seed (wide
# intervals), the IT2 model against its type-1 twin only, nothing tuned on D. The full protocol is
# for a GPU, where the episodes of a chunk run vmapped.
scene:
  duration: 28.0          # episode length [s]: the 27 s limit and a second to see the block rest
  peg_jitter: 0.015       # pegs placed uniformly ±15 mm around their nominal positions
demo_pairs: [[a, b], [b, a]]  # (left hand, right hand): A's left with B's right, B's left with A's right
demos_per_operator: 8     # human–human demonstrations per pair (a whole number of chunks)
holdout_fraction: 0.2
validation_episodes: 4    # closed-loop episodes with the validation operator D, per seed (nothing is tuned here)
episodes: 8               # closed-loop episodes with the test operator C, per seed
chunk_size: 4             # every batch runs in chunks of this size (one compilation)
time_limit_s: 27.0
models: [it2pfmbl, pfmb]
perception: {block_noise: 0.002, jaw_noise: 0.03, peg_noise: 0.001, latency: 0.08, drop_prob: 0.1}
grip_close_below: 0.4
grip_open_above: 0.7
fit:
  clustering: {n_rules: 8}
  model: {degree: 1}
  lstsq: {mode: local, ridge: 1.0e-3, degree_penalty: 0.0, huber_delta: 1.345}
  finetune: {method: gradient, epochs: 100, batch_size: 1024, steps_per_epoch: 5, patience: 10}
seeds: [0, 1, 2, 3, 4]
record_episodes: 2
output: results/partner
