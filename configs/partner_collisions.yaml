# configs/partner_full.yaml with the jaws colliding with the block (docs/partner.md, "Jaw–block collisions").
# Scene, operators, tracker and partner defaults are in fuzzyjax/partner/config.py and fuzzyjax/sim/peg_transfer/.
scene:
  jaw_collisions: true    # the jaws collide with the block (MJX capsule–box contacts)
  duration: 36.0          # episode length [s]; the paper's task took up to 27 s
  peg_jitter: 0.015       # pegs placed uniformly ±15 mm around their nominal positions
demo_pairs: [[a, b], [b, a]]  # (left hand, right hand): A's left with B's right, B's left with A's right
demos_per_operator: 60    # human–human demonstrations per pair
holdout_fraction: 0.2
validation_episodes: 100  # closed-loop episodes with the validation operator D, per seed
episodes: 100             # closed-loop episodes with the test operator C, per seed
chunk_size: 100           # every batch runs in chunks of this size (one compilation)
time_limit_s: 27.0
models: [it2pfmbl, pfmb, ts]
perception: {block_noise: 0.002, jaw_noise: 0.03, peg_noise: 0.001, latency: 0.08, drop_prob: 0.1}
grip_close_below: 0.4
grip_open_above: 0.7
fit:
  clustering: {n_rules: 12}
  model: {degree: 1}
  lstsq: {mode: local, ridge: 1.0e-3, degree_penalty: 0.0, huber_delta: 1.345}
  finetune: {method: gradient, epochs: 300, batch_size: 1024, steps_per_epoch: 10, patience: 20}
tuning:
  n_rules: [8, 12, 16]    # chosen per seed and model on operator D
seeds: [0, 1, 2, 3, 4]
record_episodes: 3
output: results/partner_collisions
