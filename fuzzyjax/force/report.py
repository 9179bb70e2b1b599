"""Tables, CSV/JSON files and plots of the force-estimation protocols (:mod:`fuzzyjax.force.protocols`).

Besides its files, every writer puts its docs tables in ``tables/<name>.md``
(:func:`fuzzyjax.provenance.write_tables`) and returns their names with its figures,
for the run's ``run.json`` (:mod:`fuzzyjax.provenance`), from which ``fuzzyjax report`` fills the
docs (:mod:`fuzzyjax.force.docs`).
"""

from __future__ import annotations

import csv
import json
import logging
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from fuzzyjax.force import figures
from fuzzyjax.provenance import write_tables
from fuzzyjax.stats import paired_difference

if TYPE_CHECKING:  # annotation only: the recording module imports this one
    from fuzzyjax.force.recording import TrialRecord

logger = logging.getLogger(__name__)

AXES = ("x", "y", "z")  # the force axes
TRIAL_COLUMNS = ("trial", "level", "x", "y", "rmse")  # trials.csv after the point's labels


class Presses(NamedTuple):
    """Where the trials press the block: ``levels: (trials,)`` depth levels, ``xy: (trials, 2)``
    press points [m] (:func:`fuzzyjax.force.data.press_points`) and the block's ``size`` ``(x, y)``
    [m], centred at the origin (``None``: not known)."""

    levels: np.ndarray
    xy: np.ndarray
    size: tuple[float, float] | None = None


class Written(NamedTuple):
    """What a writer produced for ``run.json``: its docs ``tables`` and ``figures`` ``{file: caption}``."""

    tables: list[str]
    figures: dict[str, str]


COLUMNS = ("model", "fraction", "seed", "n_train", "rmse", "mae", "srmse", "smae", "nrmse")
LEVELS = ("shallow", "medium", "deep")
PRESSING_AXIS = "z"  # the force axis normal to the pressed surface
SCOPES = (("all", ""),) + tuple((lv, f"level{k}/") for k, lv in enumerate(LEVELS))  # (depth, metric prefix)
PAIRED_COLUMNS = (
    "model",
    "baseline",
    "fraction",
    "n",
    "mean_a",
    "mean_b",
    "mean_diff",
    "ci_low",
    "ci_high",
    "boot_low",
    "boot_high",
    "p",
    "wins",
)


def reference_model(models) -> str | None:
    """The IT2 model the others are compared with: ``it2pfmbl`` when present, else the first
    ``it2*`` model, else ``None``."""
    models = list(models)
    if "it2pfmbl" in models:
        return "it2pfmbl"
    return next((m for m in models if m.startswith("it2")), None)


def write_fewshot(
    out_dir: Path,
    rows: list[dict],
    timing: dict,
    trial_errors: dict | None = None,
    presses: Presses | None = None,
    selection: dict | None = None,
) -> Written:
    """``points.csv`` (one row per model x fraction x seed), ``paired.csv`` and ``paired.md``
    (:func:`paired_fewshot`), ``fewshot.md`` (:func:`fewshot_markdown`), ``timing.json``,
    ``fewshot.png``; with ``trial_errors`` (``{model: (P, trials)}`` per-trial test RMSE, the points
    in the order of ``rows``) and ``presses``, ``trials.csv`` (:func:`write_trials`); with
    ``selection`` (``{model: [point entry]}``), ``selection.json`` and, where its entries carry
    every candidate's test scores, ``learning_curves.png`` (:func:`fuzzyjax.force.figures.learning_curves`)."""
    with open(out_dir / "points.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=COLUMNS)
        w.writeheader()
        w.writerows(rows)
    paired = paired_fewshot(rows)
    with open(out_dir / "paired.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=PAIRED_COLUMNS)
        w.writeheader()
        w.writerows(paired)
    tables = {"fewshot": fewshot_markdown(rows), "paired": paired_fewshot_markdown(paired)}
    (out_dir / "paired.md").write_text(tables["paired"])
    (out_dir / "fewshot.md").write_text(tables["fewshot"])
    (out_dir / "timing.json").write_text(json.dumps(timing, indent=2))
    plot_fewshot(rows, out_dir / "fewshot.png")
    figs = {"fewshot.png": "Few-shot sweep: test error vs training fraction (mean ± std over seeds)"}
    if trial_errors is not None and presses is not None:
        entries = []
        for name, errors in trial_errors.items():
            points = [r for r in rows if r["model"] == name]
            labels = [{"model": name, "fraction": r["fraction"], "seed": r["seed"]} for r in points]
            entries += list(zip(labels, errors))
        write_trials(out_dir / "trials.csv", entries, presses)
    if selection is not None:
        write_selection(out_dir, selection)
        curves = figures.learning_curves(selection)
        if curves is None:
            logger.info("fewshot: selection.json has no test scores per candidate; learning_curves.png not written")
        else:
            figures.plot_learning_curves(curves, out_dir / "learning_curves.png", selected=aggregate(rows, "rmse"))
            figs["learning_curves.png"] = "Learning curves per model and degree (each degree's best ridge by CV)"
    return Written(write_tables(out_dir, tables), figs)


def write_selection(out_dir: Path, selection: dict) -> Path:
    """``selection.json``: ``selection`` (``{model: [point entry]}``: per point its labels, the
    settings CV chose, every candidate and its CV MSE), NaN as ``null``."""
    path = out_dir / "selection.json"
    path.write_text(json.dumps(_json_safe(selection), indent=1))
    return path


def write_trials(path: Path, entries: list[tuple[dict, np.ndarray]], presses: Presses) -> Path:
    """``trials.csv``: per entry (the point's labels, e.g. ``{"model", "condition", "seed"}``, and its
    per-trial RMSE ``(trials,)``, NaN for training trials) one row per test trial: the labels,
    then :data:`TRIAL_COLUMNS` (index, depth level, press point ``x, y`` [m], test RMSE [N])."""
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        if entries:
            w.writerow([*entries[0][0], *TRIAL_COLUMNS])
        for labels, errors in entries:
            errors = np.asarray(errors)
            for i in np.flatnonzero(np.isfinite(errors)):
                x, y = presses.xy[i]
                cells = [int(i), int(presses.levels[i]), f"{x:.6g}", f"{y:.6g}", f"{errors[i]:.6g}"]
                w.writerow([*labels.values(), *cells])
    return path


def fewshot_markdown(rows: list[dict], metric: str = "rmse") -> str:
    """The mean ± std over seeds of ``metric`` per model (rows) and training fraction (columns)."""
    stats = aggregate(rows, metric)
    fractions = sorted({r["fraction"] for r in rows})
    n_train = {f: sorted({r["n_train"] for r in rows if r["fraction"] == f}) for f in fractions}
    seeds = len({r["seed"] for r in rows})
    label = {"rmse": "Test RMSE per trial [N]", "nrmse": "Test NRMSE", "srmse": "Test SRMSE [N]"}.get(metric, metric)
    head = [f"{f:g} ({'/'.join(map(str, n_train[f]))})" for f in fractions]
    lines = [
        f"{label}, mean ± std over {seeds} seeds; columns: training fraction (training trials).",
        "",
        "| model | " + " | ".join(head) + " |",
        "|---" * (1 + len(fractions)) + "|",
    ]
    for name, (fr, mean, std) in stats.items():
        cells = {f: f"{m:.2f} ± {s:.2f}" for f, m, s in zip(fr, mean, std)}
        lines.append(f"| {name} | " + " | ".join(cells.get(f, "–") for f in fractions) + " |")
    return "\n".join(lines) + "\n"


def paired_fewshot(rows: list[dict], metric: str = "srmse", confidence: float = 0.95) -> list[dict]:
    """Per fraction, :func:`reference_model` against each other model of ``rows``, paired by seed:
    one row per fraction x baseline with the columns :data:`PAIRED_COLUMNS` (``a`` is the
    reference model, ``b`` the baseline; see :func:`fuzzyjax.stats.paired_difference`). Only the
    seeds that both models have at that fraction are paired."""
    models = list(dict.fromkeys(r["model"] for r in rows))
    model = reference_model(models)
    if model is None:
        return []
    scores = {}
    for r in rows:
        key = (r["model"], r["fraction"])
        if r["seed"] in scores.setdefault(key, {}):
            raise ValueError(f"rows: model {r['model']!r}, fraction {r['fraction']}, seed {r['seed']} appears twice")
        scores[key][r["seed"]] = r[metric]
    out = []
    for fraction in sorted({r["fraction"] for r in rows}):
        mine = scores.get((model, fraction), {})
        for name in models:
            other = scores.get((name, fraction), {})
            seeds = sorted(mine.keys() & other.keys())
            if name == model or not seeds:
                continue
            res = paired_difference([mine[s] for s in seeds], [other[s] for s in seeds], confidence)
            out.append(
                {"model": model, "baseline": name, "fraction": fraction, **{k: res[k] for k in PAIRED_COLUMNS[3:]}}
            )
    return out


def paired_fewshot_markdown(paired: list[dict], metric: str = "srmse", confidence: float = 0.95) -> str:
    """The rows of :func:`paired_fewshot` as a markdown table."""
    if not paired:
        return "No IT2 model to compare with.\n"
    model = paired[0]["model"]
    lines = [
        _paired_caption(model, metric, confidence, "same seed"),
        "",
        f"| fraction | baseline | n | {metric.upper()} {model} | {metric.upper()} baseline | difference "
        f"| {confidence * 100:g} % t CI | {confidence * 100:g} % bootstrap CI | Wilcoxon p | wins |",
        "|---" * 10 + "|",
    ]
    for r in paired:
        lines.append(
            f"| {r['fraction']:g} | {r['baseline']} | {r['n']} | {r['mean_a']:.2f} | {r['mean_b']:.2f} | "
            f"{_paired_cells(r)} |"
        )
    return "\n".join(lines) + "\n"


def _paired_caption(model: str, metric: str, confidence: float, pairing: str) -> str:
    return (
        f"Paired {metric.upper()} differences, {model} − baseline ({pairing}; negative: {model} lower): "
        f"mean, {confidence * 100:g} % t and percentile-bootstrap confidence intervals, "
        "two-sided Wilcoxon signed-rank p, "
        f"seeds where {model} is lower."
    )


def _paired_cells(r: dict) -> str:
    """``difference | t CI | bootstrap CI | p | wins`` of a :func:`fuzzyjax.stats.paired_difference` result."""
    interval = lambda lo, hi: "–" if np.isnan(r[lo]) else f"[{r[lo]:.2f}, {r[hi]:.2f}]"
    p = "–" if np.isnan(r["p"]) else f"{r['p']:.3f}" if r["p"] >= 1e-3 else f"{r['p']:.1e}"
    cis = f"{interval('ci_low', 'ci_high')} | {interval('boot_low', 'boot_high')}"
    return f"{r['mean_diff']:.2f} | {cis} | {p} | {round(r['wins'] * r['n'])}/{r['n']}"


def _json_safe(x):
    """NaN as ``null`` (JSON has no NaN), NumPy scalars and arrays as Python numbers and lists."""
    if isinstance(x, dict):
        return {k: _json_safe(v) for k, v in x.items()}
    if isinstance(x, (list, tuple, np.ndarray)):
        return [_json_safe(v) for v in x]
    if isinstance(x, np.generic):
        x = x.item()
    return None if isinstance(x, float) and np.isnan(x) else x


def aggregate(rows: list[dict], metric: str) -> dict:
    """``{model: (fractions, mean, std)}`` of ``metric`` over seeds."""
    out = {}
    for name in dict.fromkeys(r["model"] for r in rows):
        fr = sorted({r["fraction"] for r in rows if r["model"] == name})
        vals = [[r[metric] for r in rows if r["model"] == name and r["fraction"] == f] for f in fr]
        out[name] = (np.array(fr), np.array([np.mean(v) for v in vals]), np.array([np.std(v) for v in vals]))
    return out


def plot_fewshot(rows: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    for ax, metric, label in ((axes[0], "rmse", "test RMSE per trial [N]"), (axes[1], "nrmse", "test NRMSE")):
        for name, (fr, mean, std) in aggregate(rows, metric).items():
            ax.plot(fr, mean, marker="o", label=name)
            ax.fill_between(fr, mean - std, mean + std, alpha=0.2)
        ax.set_xscale("log")
        ax.set_xlabel("training fraction of the trials")
        ax.set_ylabel(label)
        ax.grid(True, which="both", alpha=0.3)
    axes[0].legend()
    fig.suptitle("Few-shot force estimation (mean ± std over seeds)")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def _axis_names(m: int) -> tuple[str, ...]:
    return AXES if m == len(AXES) else tuple(str(j) for j in range(m))


def table_rows(results: dict) -> list[dict]:
    """One row per model x condition x scope (all / each depth), mean and std over seeds of SRMSE,
    SMAE and, where the results have them, the per-axis SRMSE (``srmse_<axis>_*``) and RRMSE."""
    rows = []
    for name, by_cond in results.items():
        for cond, res in by_cond.items():
            for scope, prefix in SCOPES:
                row = {"model": name, "condition": cond, "depth": scope}
                values = {m: res[prefix + m] for m in ("srmse", "smae", "rrmse") if prefix + m in res}
                if prefix + "srmse_axis" in res:
                    axis = np.asarray(res[prefix + "srmse_axis"])
                    values |= {f"srmse_{a}": axis[:, j] for j, a in enumerate(_axis_names(axis.shape[1]))}
                for metric, v in values.items():
                    row[f"{metric}_mean"], row[f"{metric}_std"] = float(np.mean(v)), float(np.std(v))
                rows.append(row)
    return rows


def paired(results: dict, metric: str = "srmse", confidence: float = 0.95) -> dict:
    """:func:`reference_model` against every other model, per condition and depth, paired by seed
    (:func:`fuzzyjax.stats.paired_difference` of ``metric``; ``a`` the reference model, ``b`` the
    baseline). ``{"model", "metric", "confidence", "baselines": {baseline: {condition: {depth:
    stats}}}}`` and, where the results have ``<metric>_axis``, ``"axes": {baseline: {condition:
    {axis: stats}}}`` over all depths; ``{}`` without an IT2 model."""
    model = reference_model(results)
    if model is None:
        return {}
    mine = results[model]
    out, axes = {}, {}
    for name, by_cond in results.items():
        if name == model:
            continue
        conds = [c for c in mine if c in by_cond]
        out[name] = {
            cond: {
                scope: paired_difference(mine[cond][p + metric], by_cond[cond][p + metric], confidence)
                for scope, p in SCOPES
            }
            for cond in conds
        }
        if all(metric + "_axis" in r[c] for r in (mine, by_cond) for c in conds):
            axes[name] = {}
            for cond in conds:
                a, b = (np.asarray(r[cond][metric + "_axis"]) for r in (mine, by_cond))
                names = _axis_names(a.shape[1])
                axes[name][cond] = {n: paired_difference(a[:, j], b[:, j], confidence) for j, n in enumerate(names)}
    pair = {"model": model, "metric": metric, "confidence": confidence, "baselines": out}
    return pair | ({"axes": axes} if axes else {})


def write_compare(
    out_dir: Path, results: dict, timing: dict, presses: Presses | None = None, selection: dict | None = None
) -> Written:
    """``summary.csv`` (:func:`table_rows`), ``summary.json`` (``{model: {srmse_mean, ...}}``, models
    only: SRMSE and SMAE, per axis, RRMSE overall and per depth; ``robust_`` for the corrupted
    training forces), ``paired.json`` (:func:`paired`: the IT2 model against each baseline, NaN as
    ``null``), ``timing.json``, ``summary.md`` (every table of :func:`compare_tables`), ``compare.png``; with
    ``presses`` and per-trial errors in the results (``rmse_trial``), ``trials.csv``
    (:func:`write_trials`) and ``error_map.png`` (:func:`fuzzyjax.force.figures.plot_error_map`); with the
    ``selection`` (``{"<model>/<condition>": [point entry]}`` of
    :func:`fuzzyjax.force.select.evaluate_selected`) its table ``selection`` (:func:`selection_markdown`)."""
    rows = table_rows(results)
    with open(out_dir / "summary.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(dict.fromkeys(k for r in rows for k in r)))
        w.writeheader()
        w.writerows(rows)
    summary = {}
    for r in rows:
        entry = summary.setdefault(r["model"], {})
        prefix = "" if r["condition"] == "clean" else "robust_"
        if r["depth"] == "all":
            entry.update({prefix + k: v for k, v in r.items() if k.endswith(("_mean", "_std"))})
        else:
            rrmse = {k: v for k, v in r.items() if k.startswith("rrmse_")}
            entry.update({prefix + k.replace("rrmse_", f"rrmse_{r['depth']}_"): v for k, v in rrmse.items()})
    pair = paired(results)
    (out_dir / "summary.json").write_text(json.dumps(summary, indent=2))
    (out_dir / "paired.json").write_text(json.dumps(_json_safe(pair), indent=2))
    (out_dir / "timing.json").write_text(json.dumps(timing, indent=2))
    tables = compare_tables(rows, pair, seeds=_seed_count(results))
    if selection:
        tables["selection"] = selection_markdown(selection)
    (out_dir / "summary.md").write_text("\n".join(tables.values()))
    plot_compare(rows, out_dir / "compare.png")
    figs = {"compare.png": "SRMSE and SMAE per depth at the comparison fraction (mean ± std over seeds)"}
    if presses is not None and all("rmse_trial" in res for by in results.values() for res in by.values()):
        entries = [
            ({"model": name, "condition": cond, "seed": s}, errors)
            for name, by_cond in results.items()
            for cond, res in by_cond.items()
            for s, errors in enumerate(np.asarray(res["rmse_trial"]))
        ]
        write_trials(out_dir / "trials.csv", entries, presses)
        clean = {name: np.asarray(by["clean"]["rmse_trial"]) for name, by in results.items() if "clean" in by}
        figures.plot_error_map(clean, presses, out_dir / "error_map.png", condition="clean training forces")
        figs["error_map.png"] = "Per-trial test RMSE at the press point, mean over seeds (clean training forces)"
    return Written(write_tables(out_dir, tables), figs)


def _seed_count(results: dict) -> int:
    first = next(iter(next(iter(results.values())).values()))
    return len(np.atleast_1d(first["srmse"]))


def compare_tables(rows: list[dict], pair: dict, seeds: int | None = None) -> dict[str, str]:
    """The comparison's Markdown tables of :func:`table_rows` ``rows`` and :func:`paired` ``pair``:
    ``summary`` (SRMSE and SMAE per depth), with an IT2 model ``paired``, and where the rows have
    them ``axes`` (SRMSE per force axis and its paired differences) and ``depth`` (RRMSE per depth)."""
    over = "" if seeds is None else f" over {seeds} seeds"
    out = {"summary": _summary_markdown(rows, over)}
    if pair:
        out["paired"] = _paired_markdown(pair)
    if any(k.startswith("srmse_x_") or k.startswith("srmse_0_") for k in rows[0]):
        out["axes"] = _axes_markdown(rows, pair, over)
    if "rrmse_mean" in rows[0]:
        out["depth"] = _depth_markdown(rows, over)
    return out


def selection_markdown(selection: dict) -> str:
    """Table of the settings the grouped CV chose, per model and condition over the points (seeds):
    every value of every setting with the number of points that chose it, and the rule count of the
    chosen candidates' refits (median and range). ``selection``: ``{"<model>/<condition>": [point
    entry with "chosen" and "n_rules"]}``."""
    lines = [
        "Settings chosen by the grouped cross-validation inside each seed's training trials: every value "
        "chosen (in how many seeds), and the rule count of the chosen refit, median [min, max].",
        "",
        "| model | condition | chosen (seeds) | rules |",
        "|---|---|---|---|",
    ]
    for key, points in selection.items():
        model, cond = key.split("/")
        counts: dict[str, dict] = {}
        for pt in points:
            for k, v in pt["chosen"].items():
                counts.setdefault(k, {}).setdefault(v, 0)
                counts[k][v] += 1
        chosen = "; ".join(
            f"{k} " + ", ".join(f"{v:g} ({n})" for v, n in sorted(by.items())) for k, by in counts.items()
        )
        rules = np.array([pt["n_rules"] for pt in points])
        lines.append(f"| {model} | {cond} | {chosen} | {np.median(rules):g} [{rules.min()}, {rules.max()}] |")
    return "\n".join(lines) + "\n"


def _cell(r: dict, m: str, scale: float = 1.0, digits: int = 1) -> str:
    return f"{scale * r[m + '_mean']:.{digits}f} ± {scale * r[m + '_std']:.{digits}f}"


def _summary_markdown(rows: list[dict], over: str) -> str:
    lines = [
        f"SRMSE and SMAE [N] (sums over the test trials of each trial's RMSE and MAE), mean ± std{over}; "
        "clean: the measured training forces, robust: training forces with extra noise and outliers "
        "(tested against the measured forces).",
        "",
        "| model | depth | SRMSE clean | SMAE clean | SRMSE robust | SMAE robust |",
        "|---|---|---|---|---|---|",
    ]
    index = {(r["model"], r["condition"], r["depth"]): r for r in rows}
    for model in dict.fromkeys(r["model"] for r in rows):
        for depth in ("all", *LEVELS):
            c, b = index[(model, "clean", depth)], index[(model, "robust", depth)]
            lines.append(
                f"| {model} | {depth} | {_cell(c, 'srmse')} | {_cell(c, 'smae')} | "
                f"{_cell(b, 'srmse')} | {_cell(b, 'smae')} |"
            )
    return "\n".join(lines) + "\n"


def _paired_lines(pair: dict, key: str, column: str, pairing: str, prefix: str = "") -> list[str]:
    """The caption and table of the paired statistics ``pair[key]`` (``{baseline: {condition:
    {<column>: stats}}}``)."""
    model, metric, conf = pair["model"], pair["metric"], pair["confidence"]
    lines = [
        prefix + _paired_caption(model, metric, conf, pairing),
        "",
        f"| baseline | condition | {column} | difference | {conf * 100:g} % t CI | {conf * 100:g} % bootstrap CI "
        "| Wilcoxon p | wins |",
        "|---" * 8 + "|",
    ]
    for name, by_cond in pair[key].items():
        for cond, by_scope in by_cond.items():
            lines += [f"| {name} | {cond} | {scope} | {_paired_cells(r)} |" for scope, r in by_scope.items()]
    return lines


def _paired_markdown(pair: dict) -> str:
    return "\n".join(_paired_lines(pair, "baselines", "depth", "same seeds and splits")) + "\n"


def _axes_markdown(rows: list[dict], pair: dict, over: str) -> str:
    first = rows[0]
    names = [k[len("srmse_") : -len("_mean")] for k in first if k.startswith("srmse_") and k.endswith("_mean")]
    names = [a for a in names if a]  # srmse_mean is the sum over the axes
    lines = [
        f"SRMSE per force axis [N] (sum over the test trials of each trial's RMSE on that axis), all depths, "
        f"mean ± std{over}.",
        "",
        "| model | condition | " + " | ".join(f"SRMSE {a}" for a in names) + " |",
        "|---" * (2 + len(names)) + "|",
    ]
    for r in rows:
        if r["depth"] == "all":
            cells = " | ".join(_cell(r, f"srmse_{a}") for a in names)
            lines.append(f"| {r['model']} | {r['condition']} | {cells} |")
    if pair.get("axes"):
        pairing = "same seeds and splits, all depths"
        lines += ["", *_paired_lines(pair, "axes", "axis", pairing, prefix="Per force axis: ")]
    return "\n".join(lines) + "\n"


def _depth_markdown(rows: list[dict], over: str) -> str:
    lines = [
        "RRMSE per depth [%]: the mean per-trial test RMSE over the RMS of the measured test force, both over "
        "the test trials of that depth (`rrmse` of fuzzyjax/metrics.py). Scale-free: the deep presses' larger "
        f"forces and errors do not dominate it as they dominate SRMSE. Mean ± std{over}.",
        "",
        "| model | condition | " + " | ".join(("all", *LEVELS)) + " |",
        "|---" * (3 + len(LEVELS)) + "|",
    ]
    index = {(r["model"], r["condition"], r["depth"]): r for r in rows}
    for model, cond in dict.fromkeys((r["model"], r["condition"]) for r in rows):
        cells = [_cell(index[(model, cond, d)], "rrmse", 100.0) for d in ("all", *LEVELS)]
        lines.append(f"| {model} | {cond} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def plot_compare(rows: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    models = list(dict.fromkeys(r["model"] for r in rows))
    scopes = ("all", *LEVELS)
    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    width = 0.8 / len(models)
    for ax, metric in zip(axes, ("srmse", "smae")):
        for i, model in enumerate(models):
            sel = [
                next(r for r in rows if r["model"] == model and r["condition"] == "clean" and r["depth"] == s)
                for s in scopes
            ]
            ax.bar(
                np.arange(len(scopes)) + i * width,
                [r[f"{metric}_mean"] for r in sel],
                width,
                yerr=[r[f"{metric}_std"] for r in sel],
                label=model,
                capsize=2,
            )
        ax.set_xticks(np.arange(len(scopes)) + 0.4 - width / 2, scopes)
        ax.set_ylabel(f"{metric.upper()} over test trials [N]")
    axes[0].legend(fontsize=8)
    fig.suptitle("Force estimation at the comparison fraction (mean ± std over seeds)")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def plot_band(path: Path, rows: Mapping[str, Sequence[TrialRecord]], axis: str = PRESSING_AXIS) -> None:
    """``band.png``: one row of panels per entry of ``rows`` (e.g. a model), one panel per trial:
    the measured and predicted force on ``axis`` over time with the Karnik–Mendel interval and,
    for a calibrated record, the split-conformal band (its nominal coverage in the legend)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n_cols = max(len(records) for records in rows.values())
    fig, axes = plt.subplots(
        len(rows), n_cols, figsize=(4 * n_cols, 3 * len(rows)), squeeze=False, sharex=True, constrained_layout=True
    )
    for ax in axes.flat:
        ax.set_visible(False)
    for r, (label, records) in enumerate(rows.items()):
        for c, rec in enumerate(records):
            j = rec.axis_names.index(axis)
            ax = axes[r, c]
            ax.set_visible(True)
            if rec.calibrated_lower is not None and rec.calibrated_upper is not None:
                assert rec.coverage is not None  # the three go together (TrialRecord)
                # edged and faint: the KM interval inside it keeps its own colour
                lo, hi = rec.calibrated_lower[:, j], rec.calibrated_upper[:, j]
                ax.fill_between(rec.t, lo, hi, color="tab:orange", alpha=0.12, lw=0)
                ax.plot(
                    rec.t, lo, color="tab:orange", lw=0.8, label=f"calibrated band (nominal {100 * rec.coverage:g} %)"
                )
                ax.plot(rec.t, hi, color="tab:orange", lw=0.8)
            ax.fill_between(
                rec.t, rec.lower[:, j], rec.upper[:, j], color="tab:blue", alpha=0.3, lw=0, label="KM interval"
            )
            ax.plot(rec.t, rec.measured[:, j], color="0.15", lw=1.0, label="measured")
            ax.plot(rec.t, rec.predicted[:, j], color="tab:blue", lw=1.2, label="predicted")
            ax.set_title(f"{rec.depth}: {rec.name}", fontsize=9)
            ax.grid(True, alpha=0.3)
            if c == 0:
                ax.set_ylabel(f"{label}\nforce {axis} [N]" if label else f"force {axis} [N]")
            if r == len(rows) - 1:
                ax.set_xlabel("time [s]")
    axes[0, 0].legend(fontsize=7, loc="upper left")
    fig.savefig(path, dpi=120)
    plt.close(fig)
