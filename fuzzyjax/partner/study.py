"""A study over the shared-control protocol: one protocol run (:func:`fuzzyjax.partner.protocol.run_partner`)
per point of a grid of config overrides (``fuzzyjax study configs/partner_study.yaml``).

Each point starts from the ``base`` protocol config, applies ``set`` and then one value of every
``grid`` axis (``key=[v1, v2, ...]``, the ``--set`` syntax with a list of values), and writes its
own protocol outputs to ``output/<point>/``. A point whose folder already holds a finished run of
the same config is read back instead of run again, so an interrupted study picks up where it
stopped. The study writes ``study.csv`` (every point, phase and condition), the tables ``study``,
``study_paired`` (the models against each other within a point) and ``study_points`` (every point
against the first, per condition, on the same episodes) in ``tables/``, ``study.png`` (completion
within the limit and operator effort against the first axis) and ``run.json``.
"""

from __future__ import annotations

import csv
import dataclasses
import itertools
import json
import logging
import math
import time
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from fuzzyjax.partner.config import PartnerConfig
from fuzzyjax.partner.report import comparison
from fuzzyjax.partner.tables import interval_cell, markdown_table, number
from fuzzyjax.provenance import RUN_FILE, run_record, write_run, write_tables
from fuzzyjax.schema import Config, ConfigError, apply_overrides, check, from_dict, load_yaml, to_dict

logger = logging.getLogger(__name__)

SUMMARY = "summary.json"
# the per-condition measures a study row keeps (each its mean over seeds and bootstrap interval)
_MEASURES = ("within_limit", "success", "operator_effort_s", "handover_wait_s")


@dataclasses.dataclass(frozen=True)
class StudyConfig(Config):
    """A grid of protocol runs (module docstring)."""

    base: str = "configs/partner_full.yaml"  # the protocol config every point starts from
    set: tuple[str, ...] = ()  # key=value overrides of base for every point
    grid: tuple[str, ...] = ()  # key=[v1, v2, ...]: every combination of the axes' values is one point
    output: str = "results/partner_study"

    def validate(self) -> None:
        check(len(self.grid) >= 1, "grid", "needs at least one axis key=[v1, v2, ...]")
        keys = [parse_axis(item, f"grid[{i}]")[0] for i, item in enumerate(self.grid)]
        check(len(set(keys)) == len(keys), "grid", f"an axis appears twice: {keys}")
        check("output" not in keys, "grid", "output is set per point (output/<point>), not an axis")


def parse_axis(item: str, where: str) -> tuple[str, list]:
    """``(key, values)`` of one grid axis ``key=[v1, ...]`` (values parsed as YAML)."""
    key, sep, raw = item.partition("=")
    check(bool(sep and key), where, f"{item!r}: expected key=[v1, v2, ...]")
    try:
        values = yaml.safe_load(raw)
    except yaml.YAMLError:
        values = None
    if not isinstance(values, list) or not values:
        raise ConfigError(where, f"{item!r}: the values must be a non-empty list")
    return key.strip(), values


def _short(value: Any) -> str:
    if isinstance(value, list):
        return "+".join(map(_short, value)) or "none"
    return str(value)


def points(cfg: StudyConfig) -> list[dict[str, Any]]:
    """Every point of the grid: ``{key: value}`` per axis, the first axis varying slowest."""
    axes = [parse_axis(item, f"grid[{i}]") for i, item in enumerate(cfg.grid)]
    return [dict(zip([k for k, _ in axes], combo)) for combo in itertools.product(*(v for _, v in axes))]


def label(point: dict[str, Any]) -> str:
    """The folder name of a point: ``leaf=value`` per axis, joined by ``,``."""
    return ",".join(f"{key.rsplit('.', 1)[-1]}={_short(v)}" for key, v in point.items())


def point_config(cfg: StudyConfig, point: dict[str, Any]) -> PartnerConfig:
    """The protocol config of ``point``: ``base``, then ``set``, then the point's values, its
    output ``output/<label>``. A bad value is a :class:`ConfigError` naming the key and the point."""
    overrides = [*cfg.set, *(f"{k}={json.dumps(v)}" for k, v in point.items())]
    data = apply_overrides(load_yaml(cfg.base), overrides)
    data["output"] = str(Path(cfg.output) / label(point))
    try:
        return from_dict(PartnerConfig, data)
    except ConfigError as err:
        where, _, message = str(err).partition(": ")
        raise ConfigError(where, f"{message} (grid point {label(point)} of {cfg.base})") from None


def _finished(folder: Path, config: PartnerConfig) -> dict | None:
    """The summary of an earlier finished run of ``config`` in ``folder``, else ``None``."""
    try:
        if not (folder / RUN_FILE).is_file():
            return None
        summary = json.loads((folder / SUMMARY).read_text())
    except (OSError, ValueError):
        return None
    same = json.loads(json.dumps(to_dict(config))) == summary.get("config")
    return summary if same else None


def run_study(cfg: StudyConfig, command: str | None = None) -> dict[str, Any]:
    """Run (or read back) every point of ``cfg`` and write the study's outputs (module docstring).
    Returns ``{"points": [(point, summary), ...], "files": {...}}``."""
    from fuzzyjax.partner.protocol import run_partner
    from fuzzyjax.partner.report import write_partner

    tic = time.perf_counter()
    grid = points(cfg)
    configs = [point_config(cfg, p) for p in grid]  # every point checked before any runs
    done = []
    for i, (point, config) in enumerate(zip(grid, configs)):
        folder = Path(config.output)
        summary = _finished(folder, config)
        if summary is None:
            logger.info("study: point %d/%d %s", i + 1, len(grid), label(point))
            files = write_partner(folder, run_partner(config), config)
            summary = json.loads(Path(files["summary"]).read_text())
        else:
            logger.info("study: point %d/%d %s: finished earlier, read back", i + 1, len(grid), label(point))
        done.append((point, summary))
    out = Path(cfg.output)
    files: dict[str, Any] = {"csv": write_csv(out / "study.csv", done)}
    markdown = {"study": study_markdown, "study_paired": paired_markdown, "study_points": points_markdown}
    tables = write_tables(out, {name: make(done) for name, make in markdown.items()})
    files["plot"] = plot_study(out / "study.png", done)
    figures = {"study.png": "Completion within the limit and operator effort of operator C against the study's grid"}
    files["run"] = write_run(out, run_record("partner_study", time.perf_counter() - tic, command, tables, figures))
    return {"points": done, "files": files}


def rows(done: list[tuple[dict, dict]]) -> list[dict[str, Any]]:
    """One row per point, phase (test: operator C, validation: D) and condition: the point's
    values, the measures' means over seeds with their bootstrap intervals, the effective time's
    pooled median."""
    out = []
    for point, summary in done:
        for phase in ("test", "validation"):
            for condition, m in summary[phase]["conditions"].items():
                row = {**point, "phase": phase, "condition": condition}
                for key in _MEASURES:
                    row[key] = m[key]["mean"]
                    row[f"{key}_low"], row[f"{key}_high"] = m[key]["boot_low"], m[key]["boot_high"]
                row["effective_time_s_median"] = m["effective_time_s"]["pooled_median"]
                row["n_episodes"], row["n_seeds"] = m["success"]["n_episodes"], m["success"]["n_seeds"]
                out.append(row)
    return out


def write_csv(path: Path, done: list[tuple[dict, dict]]) -> Path:
    table = rows(done)
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(table[0]))
        writer.writeheader()
        writer.writerows(
            {k: ("" if v is None else json.dumps(v) if isinstance(v, list) else v) for k, v in r.items()} for r in table
        )
    return path


def study_markdown(done: list[tuple[dict, dict]]) -> str:
    """Per point and condition: operator C's completion within the limit and effort, and D's
    completion within the limit (the validation operator, on which a point would be chosen)."""
    keys = list(done[0][0])
    caption = (
        "Per grid point and condition: mean over seeds of the per-seed share of episodes completed within the "
        "limit (%) and of the operator's effort (s), with 95 % percentile-bootstrap intervals over seeds; C is "
        "the test operator, D the validation operator."
    )
    head = [*keys, "condition", "C within limit", "C effort [s]", "D within limit", "D effort [s]"]
    rows: list[list[str]] = []
    for point, summary in done:
        for condition, c in summary["test"]["conditions"].items():
            d = summary["validation"]["conditions"][condition]
            cells = [
                number(c["within_limit"]["mean"], 0, 100.0) + interval_cell(c["within_limit"], 0, 100.0),
                number(c["operator_effort_s"]["mean"], 1) + interval_cell(c["operator_effort_s"], 1),
                number(d["within_limit"]["mean"], 0, 100.0) + interval_cell(d["within_limit"], 0, 100.0),
                number(d["operator_effort_s"]["mean"], 1) + interval_cell(d["operator_effort_s"], 1),
            ]
            rows.append([*map(_short, point.values()), condition, *cells])
    return markdown_table(caption, head, rows)


def paired_markdown(done: list[tuple[dict, dict]]) -> str:
    """Per point, the first model against every other model and against the operator alone
    (test operator C): McNemar's exact test of completion within the limit and the paired
    difference of the operator's effort."""
    keys = list(done[0][0])
    caption = (
        "Test operator C, per grid point: the first model (a) against each other condition (b) on the same "
        "episodes. Completion within the limit: episodes only a / only b completed, McNemar's exact p. "
        "Operator effort: mean difference a − b of the per-seed means [95 % bootstrap CI], Wilcoxon p."
    )
    head = [*keys, "a vs b", "within limit: only a / only b", "McNemar p", "effort a − b [s]", "Wilcoxon p"]
    rows: list[list[str]] = []
    for point, summary in done:
        test = summary["test"]
        first = summary["partner_model"]
        comparisons = {"alone": test["vs_alone"][first]}
        for name, comp in test["between"].items():
            a, _, b = name.partition("_vs_")
            if a == first:
                comparisons[b] = comp
        for other, comp in comparisons.items():
            t, d = comp["mcnemar"]["within_limit"], comp["differences"]["operator_effort_s"]
            effort = "–" if d is None else number(d["mean_diff"], 1) + interval_cell(d, 1)
            p = "–" if d is None else number(d["p"], 3)
            cells = [f"{first} vs {other}", f"{t['a_only']} / {t['b_only']}", number(t["p"], 3), effort, p]
            rows.append([*map(_short, point.values()), *cells])
    return markdown_table(caption, head, rows)


def against_first(first: dict, other: dict, condition: str) -> dict | None:
    """Test operator C with ``condition`` at point ``other`` against the first point: McNemar's
    exact test of completion within the limit on the pooled episodes and the paired difference
    (other − first) of the per-seed mean effort. ``None`` unless both summaries hold the
    condition's per-episode measures for the same seeds and episode counts: the points then share
    C's episodes (the grid's axes leave ``seeds``, ``episodes``, operators and scene as they are)."""
    a, b = other.get("per_episode"), first.get("per_episode")
    if not a or not b or a["seeds"] != b["seeds"] or condition not in a["test"] or condition not in b["test"]:
        return None
    ea, eb = a["test"][condition], b["test"][condition]
    if [len(x) for x in ea["within_limit"]] != [len(x) for x in eb["within_limit"]]:
        return None
    # per seed, the measures of its episodes (JSON's null for NaN reads back as NaN in comparison)
    per_seed = lambda e: [{m: e[m][i] for m in ("within_limit", "operator_effort_s")} for i in range(len(a["seeds"]))]
    comp = comparison(per_seed(ea), per_seed(eb), measures=("operator_effort_s",), binary=("within_limit",))
    return {"mcnemar": comp["mcnemar"]["within_limit"], "effort": comp["differences"]["operator_effort_s"]}


def points_markdown(done: list[tuple[dict, dict]]) -> str:
    """Per condition, every point after the first against the first point (:func:`against_first`)."""
    keys = list(done[0][0])
    caption = (
        "Test operator C, per condition: each grid point (a) against the first point (b) on the same episodes "
        "(same seeds and episode draws). Completion within the limit: episodes only a / only b completed, "
        "McNemar's exact p. Operator effort: mean difference a − b of the per-seed means [95 % bootstrap CI], "
        "Wilcoxon p. –: the points do not share their episodes."
    )
    head = ["condition", *keys, "within limit: only a / only b", "McNemar p", "effort a − b [s]", "Wilcoxon p"]
    first_point, first = done[0]
    rows: list[list[str]] = []
    for condition in first["test"]["conditions"]:
        for point, summary in done[1:]:
            comp = against_first(first, summary, condition)
            if comp is None:
                cells = ["–"] * 4
            else:
                t, d = comp["mcnemar"], comp["effort"]
                cells = [f"{t['a_only']} / {t['b_only']}", number(t["p"], 3), "–", "–"]
                if d is not None:
                    cells[2:] = [number(d["mean_diff"], 1) + interval_cell(d, 1), number(d["p"], 3)]
            rows.append([condition, *map(_short, point.values()), *cells])
    base = ", ".join(f"{k.rsplit('.', 1)[-1]}={_short(v)}" for k, v in first_point.items())
    return markdown_table(f"{caption} First point: {base}.", head, rows)


def plot_study(path: Path, done: list[tuple[dict, dict]]) -> Path:
    """Test operator C's completion within the limit and effort against the first axis, one line
    per condition and combination of the other axes' values, with the bootstrap intervals."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    table = [r for r in rows(done) if r["phase"] == "test"]
    first, *others = list(done[0][0])
    numeric = all(isinstance(r[first], (int, float)) for r in table)
    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    series: dict[str, list[dict]] = {}
    for r in table:
        name = ", ".join([r["condition"], *(f"{k.rsplit('.', 1)[-1]}={_short(r[k])}" for k in others)])
        series.setdefault(name, []).append(r)
    ticks = list(dict.fromkeys(_short(r[first]) for r in table))
    for ax, (key, scale, ylabel) in zip(
        axes,
        (("within_limit", 100.0, "completed within the limit [%]"), ("operator_effort_s", 1.0, "operator effort [s]")),
    ):
        for name, rs in series.items():
            x = [r[first] if numeric else ticks.index(_short(r[first])) for r in rs]
            y = np.array([math.nan if r[key] is None else scale * r[key] for r in rs])
            lo = np.array([math.nan if r[f"{key}_low"] is None else scale * r[f"{key}_low"] for r in rs])
            hi = np.array([math.nan if r[f"{key}_high"] is None else scale * r[f"{key}_high"] for r in rs])
            line = ax.plot(x, y, "o-", label=name)[0]
            ax.fill_between(x, lo, hi, color=line.get_color(), alpha=0.15)
        ax.set(xlabel=first, ylabel=ylabel)
        if not numeric:
            ax.set_xticks(range(len(ticks)), ticks)
    axes[0].legend(fontsize=7)
    fig.suptitle("Operator C (test): mean over seeds with 95 % bootstrap intervals")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path
