# Small pressing set for tests and the quickstart: 3 levels × 4 trials, 2 s each.
# Everything not listed is as in configs/pressing.yaml (the PressingConfig defaults).
trials:
  per_level: 4
  duration: 2.0
physics:
  chunk_size: 12
sensor:
  drift_std: 0.05
