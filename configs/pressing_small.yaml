# Small pressing set for tests and the quickstart: 3 levels × 4 trials, 1 s each.
# Everything not listed is as in configs/pressing.yaml (the PressingConfig defaults).
trials:
  per_level: 4
  duration: 1.0
physics:
  chunk_size: 12
pressing:
  press_time: [0.2, 0.3]
  lift_time: [0.2, 0.3]
sensor:
  drift_std: 0.05
