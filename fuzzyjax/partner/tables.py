"""Docs-ready Markdown tables of a partner run, read from its ``summary.json`` contents
(:func:`fuzzyjax.partner.report.summary`): ``test`` and ``validation`` (every condition's measures),
``paired`` (the partner models against the operator alone and against each other), ``tuning``
(the candidates chosen on operator D) and ``trajectory`` (held-out demonstrations)."""

from __future__ import annotations

import math

# (measure, column header, scale, digits): the measures a partner can change, in the tables' order
COLUMNS = (
    ("success", "success", 100.0, 0),
    ("within_limit", "within limit", 100.0, 0),
    ("effective_time_s", "effective time [s]", 1.0, 1),
    ("operator_effort_s", "operator effort [s]", 1.0, 1),
    ("operator_left_s", "left hand [s]", 1.0, 1),
    ("handover_wait_s", "hand-over wait [s]", 1.0, 1),
    ("placement_error_mm", "placement error [mm]", 1.0, 1),
    ("grasp_retries", "grasp retries", 1.0, 2),
    ("jaw_chatter", "jaw chatter", 1.0, 2),
)
_PERCENT = ("success", "within_limit")
_TRAJECTORY = (
    ("position_rmse_mm_norm", 1),
    ("velocity_rmse_mm_s_norm", 1),
    ("velocity_rms_mm_s_norm", 1),
    ("theta_rmse_rad", 3),
)


def number(x, digits: int, scale: float = 1.0) -> str:
    """``scale · x`` with ``digits`` decimals; a dash for a missing or non-finite value."""
    return "–" if x is None or not math.isfinite(x) else f"{scale * x:.{digits}f}"


def interval_cell(row: dict, digits: int, scale: float = 1.0, keys=("boot_low", "boot_high")) -> str:
    """`` [low, high]`` of ``row``'s interval ``keys`` (empty when either is missing)."""
    lo, hi = (row.get(k) for k in keys)
    return "" if lo is None or hi is None else f" [{number(lo, digits, scale)}, {number(hi, digits, scale)}]"


def table_row(cells) -> str:
    """One Markdown table row of ``cells``."""
    return "| " + " | ".join(cells) + " |"


def markdown_table(caption: str, header: list[str], rows: list[list[str]]) -> str:
    """``caption``, a blank line and the table of ``header`` and ``rows``."""
    lines = [caption, "", table_row(header), table_row(["---"] * len(header)), *map(table_row, rows)]
    return "\n".join(lines) + "\n"


def conditions_markdown(phase: dict, operator: str, time_limit_s: float) -> str:
    """Every condition of ``phase`` (``summary["test"]`` or ``["validation"]``): per measure the
    mean over seeds of the per-seed means with its 95 % bootstrap interval (success and
    completion within the limit in %, effective time by its median)."""
    conditions = phase["conditions"]
    first = next(iter(conditions.values()))
    seeds, episodes = first["success"]["n_seeds"], first["success"]["n_episodes"]
    caption = (
        f"Operator {operator.upper()}, {seeds} seeds, {episodes} episodes per condition: mean over seeds of the "
        f"per-seed means (effective time: of the per-seed medians) with its 95 % percentile-bootstrap interval over "
        f"seeds; success and completion within {time_limit_s:g} s in % of the episodes, failures counted as not "
        f"completed."
    )
    head = ["condition", *(c[1] for c in COLUMNS)]
    rows: list[list[str]] = []
    for name, measures in conditions.items():
        cells = [name]
        for key, _, scale, digits in COLUMNS:
            m = measures[key]["median"] if key == "effective_time_s" else measures[key]
            cells.append(number(m["mean"], digits, scale) + interval_cell(m, digits, scale))
        rows.append(cells)
    return markdown_table(caption, head, rows)


def paired_markdown(phase: dict) -> str:
    """Each partner model against the operator alone and against each other model, on the same
    episodes: McNemar's exact test of success and of completion within the limit (pooled
    episodes), and the paired difference of the per-seed means of the other measures."""
    comparisons = {f"{m} vs alone": c for m, c in phase["vs_alone"].items()}
    comparisons.update({k.replace("_vs_", " vs "): c for k, c in phase["between"].items()})
    caption = (
        "Paired by episode and seed (a − b; negative: a lower). Success and completion within the limit: "
        "episodes only a / only b achieved, McNemar's exact p. The other measures: mean difference of the "
        "per-seed means with its 95 % t and percentile-bootstrap intervals and the Wilcoxon signed-rank p."
    )
    head = ["a vs b", "measure", "a", "b", "difference", "95 % t CI", "95 % bootstrap CI", "p"]
    rows: list[list[str]] = []
    for label, comp in comparisons.items():
        for key, header, scale, digits in COLUMNS:
            if key in _PERCENT:
                t = comp["mcnemar"][key]
                cells = [
                    number(t["rate_a"], 0, 100.0) + " %",
                    number(t["rate_b"], 0, 100.0) + " %",
                    f"only a {t['a_only']}, only b {t['b_only']}",
                    "",
                    "",
                    number(t["p"], 3),
                ]
            else:
                d = comp["differences"][key]
                if d is None:
                    continue
                cells = [
                    number(d["mean_a"], digits, scale),
                    number(d["mean_b"], digits, scale),
                    number(d["mean_diff"], digits, scale),
                    interval_cell(d, digits, scale, ("ci_low", "ci_high")).strip(),
                    interval_cell(d, digits, scale).strip(),
                    number(d["p"], 3),
                ]
            rows.append([label, header, *cells])
    return markdown_table(caption, head, rows)


def tuning_markdown(tuning: list[dict]) -> str:
    """Per seed and model the candidates scored on operator D and the one chosen."""
    caption = (
        "Candidates per seed and model, scored on the validation operator D (share of episodes completed within "
        "the limit, then the mean effective time); the chosen one in bold."
    )
    head = ["seed", "model", "rules", "grip band [rad]", "D within limit", "D mean effective time [s]"]
    rows: list[list[str]] = []
    for entry in tuning:
        for model, table in entry.items():
            if model == "seed":
                continue
            for i, c in enumerate(table["candidates"]):
                mark = (lambda s: f"**{s}**") if i == table["chosen"] else (lambda s: s)
                cells = [
                    str(c["n_rules"]),
                    f"{c['grip_band'][0]:g}–{c['grip_band'][1]:g}",
                    number(c["within_limit"], 0, 100.0) + " %",
                    number(c["mean_effective_s"], 1),
                ]
                rows.append([str(entry["seed"]), model, *map(mark, cells)])
    return markdown_table(caption, head, rows)


def trajectory_markdown(trajectory: dict) -> str:
    """Per model the held-out demonstrations' errors (teacher forcing), mean over seeds with its
    95 % bootstrap interval, beside the RMS of the demonstrated velocity."""
    caption = (
        "Held-out demonstrations, the models' commands on the demonstrated observations: norm over the axes of "
        "the per-axis RMSE, mean over seeds with its 95 % bootstrap interval; a partner that stands still has "
        "the velocity error of the demonstrated velocity's RMS."
    )
    head = ["model", "position RMSE [mm]", "velocity RMSE [mm/s]", "velocity RMS [mm/s]", "jaw RMSE [rad]"]
    rows: list[list[str]] = []
    for model, t in trajectory.items():
        rows.append([model, *(number(t[k]["mean"], d) + interval_cell(t[k], d) for k, d in _TRAJECTORY)])
    return markdown_table(caption, head, rows)


def partner_tables(summary: dict) -> dict[str, str]:
    """``{name: Markdown}`` of every table of a run's ``summary``."""
    limit = summary["time_limit_s"]
    return {
        "test": conditions_markdown(summary["test"], summary["test_operator"], limit),
        "paired": paired_markdown(summary["test"]),
        "validation": conditions_markdown(summary["validation"], summary["validation_operator"], limit),
        "tuning": tuning_markdown(summary["tuning"]),
        "trajectory": trajectory_markdown(summary["trajectory"]),
    }
