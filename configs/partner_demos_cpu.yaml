# The demonstration sweep of the IT2 study at CPU size: `fuzzyjax study configs/partner_demos_cpu.yaml`
# (docs/results.md). The CPU protocol (configs/partner.yaml) with the IT2, type-1 and T-S partners,
# nothing tuned, at 4, 8, 15, 30 and 60 demonstrations per pair, on seeds 5-9 with 16 test episodes
# each, so every point runs the same episodes of operator C (table study_points pairs them).
# Fixed before the run: at each point IT2 against type-1 on completion within the limit, McNemar's
# exact two-sided test on the pooled episodes (table study_paired), read with Holm's correction over
# the five points at 5 %. 22 minutes on a 2-core AMD EPYC.
base: configs/partner.yaml
set:
  - models=[it2pfmbl, pfmb, ts]
  - seeds=[5, 6, 7, 8, 9]
  - episodes=16
grid:
  - demos_per_operator=[4, 8, 15, 30, 60]
output: results/partner_demos_cpu
