"""The paper's force experiment: trials, the compared models, the few-shot and comparison
protocols, per-point selection, reports and Rerun recordings."""
