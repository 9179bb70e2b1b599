"""The force-estimation protocols: the few-shot sweep (paper Fig. 2a), the model comparison
at one training fraction (Fig. 2b) and the calibrated intervals (:mod:`fuzzyjax.force.intervals`).
Each model's sweep over fractions x seeds is one vectorised computation
(:func:`fuzzyjax.sweep.evaluate`); outputs are written by :mod:`fuzzyjax.force.report`, and last
``run.json``, what produced them (:mod:`fuzzyjax.provenance`).
"""

from __future__ import annotations

import logging
import time
from pathlib import Path

import jax
import numpy as np
import yaml

from fuzzyjax.force import intervals, report
from fuzzyjax.force.config import CompareConfig, FewshotConfig, IntervalsConfig
from fuzzyjax.force.data import (
    corrupt_forces,
    dynamics_dataset,
    load_or_simulate,
    press_points,
    stratified_split,
    sweep_points,
)
from fuzzyjax.force.models import model_spec
from fuzzyjax.force.report import COLUMNS, Presses
from fuzzyjax.force.select import evaluate_selected
from fuzzyjax.outputs import check_writable
from fuzzyjax.partial import Partial, clear, device, fingerprint
from fuzzyjax.provenance import run_record, write_run, write_tables
from fuzzyjax.schema import to_dict
from fuzzyjax.sim.pressing.trials import Trials
from fuzzyjax.sweep import evaluate

logger = logging.getLogger(__name__)

CONDITIONS = ("clean", "robust")


def _prepare(out: str, cfg, key: str = "output"):
    """The output folder ``out`` (config key ``key``), checked before any work, with the config in it, and the
    data: ``(out_dir, trials, z, u, y)``. Only the :func:`_writer` process touches the folder and saves data."""
    out_dir = Path(out)
    if _writer():
        out_dir = check_writable(out, key, folder=True)
        out_dir.mkdir(parents=True, exist_ok=True)
        (out_dir / "config.yaml").write_text(yaml.safe_dump(to_dict(cfg), sort_keys=False))
    trials = load_or_simulate(cfg.data.path, cfg.data.simulate, cfg.data.seed, save=_writer())
    return out_dir, trials, *dynamics_dataset(trials, cfg.data.premise)


def _writer() -> bool:
    """Whether this process writes a protocol's files: the only process, or process 0 of a
    distributed run (every process computes, and gathers, the same results)."""
    return jax.process_index() == 0


def _partial(out_dir: Path, cfg, *arrays) -> Partial:
    """The run's store of finished models, keyed by ``cfg`` without its output folder and the data."""
    config = to_dict(cfg)
    for section in (config, config.get("sweep") or {}):
        for key in ("output", "models"):  # a model's results depend on neither
            section.pop(key, None)
    return Partial(out_dir, fingerprint(config, *arrays))


def _reused(timing: dict, name: str, meta: dict) -> None:
    """Record in ``timing`` a model's seconds from an earlier try and the device it ran on."""
    timing[name] = meta["seconds"]
    timing.setdefault("reused", {})[name] = meta["device"]


def _presses(trials: Trials) -> Presses:
    block = trials.config.get("block", {})
    size = (block["size_x"], block["size_y"]) if "size_x" in block and "size_y" in block else None
    return Presses(trials.depth_level, press_points(trials), size)


def _finish(
    out_dir: Path, protocol: str, t0: float, command: str | None, written: report.Written, timing: dict | None = None
) -> None:
    """``run.json`` of a finished protocol; ``timing`` (``timing.json``'s) names the models it reused."""
    timing = timing or {}
    reused_on = timing.get("reused", {})
    reused = {name: timing[name] for name in reused_on}
    record = run_record(protocol, time.perf_counter() - t0, command, written.tables, written.figures, reused, reused_on)
    write_run(out_dir, record)


def run_fewshot(cfg: FewshotConfig, command: str | None = None) -> list[dict]:
    """Run the few-shot sweep of ``cfg``; writes points.csv, trials.csv, fewshot.{md,png}, paired.{csv,md},
    timing.json, with a selection selection.json and learning_curves.png, tables/ and last run.json
    (``command``: the command line it records; default ``sys.argv``). Returns the rows."""
    start = time.perf_counter()
    out_dir, trials, z, u, y = _prepare(cfg.sweep.output, cfg, "sweep.output")
    train, val, grid = sweep_points(trials.depth_level, cfg.sweep.fractions, cfg.sweep.seeds, cfg.sweep.val_trials)
    keys = jax.random.split(jax.random.key(cfg.data.seed), len(grid))
    rows, timing, chosen, trial_errors = [], {}, {}, {}
    store = _partial(out_dir, cfg, z, u, y)
    for name in cfg.sweep.models:
        kept = store.load(name)
        if kept is not None:
            res, meta = kept
            _reused(timing, name, meta)
            if meta["chosen"] is not None:
                chosen[name] = meta["chosen"]
        else:
            t0 = time.perf_counter()
            spec = model_spec(name, cfg.fit)
            if cfg.sweep.select is not None:
                res, chosen[name] = evaluate_selected(
                    spec,
                    z,
                    u,
                    y,
                    y,
                    train,
                    keys,
                    trials.depth_level,
                    cfg.sweep.select,
                    batch_size=cfg.sweep.batch_size,
                    devices=cfg.sweep.devices,
                )
            else:
                res = evaluate(
                    spec.config,
                    z,
                    spec.signal_of(u),
                    y,
                    y,
                    train,
                    keys,
                    trials.depth_level,
                    val_masks=val if cfg.sweep.val_trials > 0 else None,
                    batch_size=cfg.sweep.batch_size,
                    devices=cfg.sweep.devices,
                )
            timing[name] = time.perf_counter() - t0
            if _writer():
                store.save(name, res, {"seconds": timing[name], "chosen": chosen.get(name), "device": device()})
        trial_errors[name] = res["rmse_trial"]
        logger.info("fewshot: %s: %d fits in %.1f s", name, len(grid), timing[name])
        for i, (f, s) in enumerate(grid):
            rows.append(
                {
                    "model": name,
                    "fraction": f,
                    "seed": s,
                    "n_train": int(train[i].sum()),
                    **{k: float(res[k][i]) for k in COLUMNS[4:]},
                }
            )
    timing["total"] = sum(timing[name] for name in cfg.sweep.models)
    timing["backend"] = jax.default_backend()
    points = [{"fraction": f, "seed": s} for f, s in grid]
    selection = _selection(chosen, points) if chosen else None
    if _writer():
        written = report.write_fewshot(out_dir, rows, timing, trial_errors, _presses(trials), selection)
        _finish(out_dir, "fewshot", start, command, written, timing)
        clear(out_dir)
    return rows


def _selection(chosen: dict, points: list[dict]) -> dict:
    """``selection.json``'s contents: per model and point its labels, the settings grouped CV
    chose with their rule counts, and every candidate's CV MSE, rule count and test scores
    (:func:`fuzzyjax.force.select.evaluate_selected`)."""
    return {name: [{**pt, **c} for pt, c in zip(points, per)] for name, per in chosen.items()}


def run_compare(cfg: CompareConfig, command: str | None = None) -> dict:
    """Run the comparison of ``cfg``; writes summary.{md,csv,json}, paired.json, trials.csv, compare.png,
    error_map.png, timing.json, with a selection selection.json, tables/ and last run.json (``command``:
    as :func:`run_fewshot`). Returns ``{model: {condition: metrics}}`` (see :func:`fuzzyjax.sweep.evaluate`)."""
    start = time.perf_counter()
    out_dir, trials, z, u, y = _prepare(cfg.output, cfg)
    r = cfg.robustness
    y_bad = corrupt_forces(y, cfg.data.seed + 1, r.noise_std, r.outlier_fraction, r.outlier_scale)
    train = np.stack([stratified_split(trials.depth_level, cfg.fraction, s) for s in range(cfg.seeds)])
    keys = jax.random.split(jax.random.key(cfg.data.seed), cfg.seeds)
    results, timing, chosen = {}, {}, {}
    store = _partial(out_dir, cfg, z, u, y)
    for name in cfg.models:
        kept = store.load(name)
        if kept is not None:
            arrays, meta = kept
            results[name] = {
                c: {k[len(c) + 2 :]: v for k, v in arrays.items() if k.startswith(c + "::")} for c in CONDITIONS
            }
            chosen.update(meta["chosen"])
            _reused(timing, name, meta)
            continue
        spec = model_spec(name, cfg.fit)
        t0 = time.perf_counter()
        results[name], mine = {}, {}
        for cond, y_train in zip(CONDITIONS, (y, y_bad)):
            if cfg.select is None:
                results[name][cond] = evaluate(
                    spec.config,
                    z,
                    spec.signal_of(u),
                    y_train,
                    y,
                    train,
                    keys,
                    trials.depth_level,
                    batch_size=cfg.batch_size,
                    devices=cfg.devices,
                )
            else:
                results[name][cond], mine[f"{name}/{cond}"] = evaluate_selected(
                    spec,
                    z,
                    u,
                    y_train,
                    y,
                    train,
                    keys,
                    trials.depth_level,
                    cfg.select,
                    batch_size=cfg.batch_size,
                    devices=cfg.devices,
                )
        timing[name] = time.perf_counter() - t0
        chosen.update(mine)
        arrays = {f"{c}::{k}": v for c, res in results[name].items() for k, v in res.items()}
        store.save(name, arrays, {"seconds": timing[name], "chosen": mine, "device": device()})
        logger.info("compare: %s: %d fits in %.1f s", name, 2 * cfg.seeds, timing[name])
    written = report.write_compare(out_dir, results, timing, _presses(trials), selection=chosen)
    if chosen:
        report.write_selection(out_dir, _selection(chosen, [{"seed": s} for s in range(cfg.seeds)]))
    _finish(out_dir, "compare", start, command, written, timing)
    clear(out_dir)
    return results


def run_intervals(cfg: IntervalsConfig, command: str | None = None) -> list[dict]:
    """Run the interval calibration of ``cfg``; writes intervals.csv, intervals.md, band.png, tables/ and
    last run.json (``command``: as :func:`run_fewshot`). Returns the rows."""
    start = time.perf_counter()
    out_dir, trials, z, u, y = _prepare(cfg.output, cfg)
    rows, bands = intervals.points(cfg, trials, z, u, y)
    intervals.write(out_dir, rows, cfg.coverage, bands)
    tables = write_tables(out_dir, {"intervals": intervals.doc_table(rows, cfg.coverage)})
    _finish(out_dir, "intervals", start, command, report.Written(tables, {"band.png": "calibrated band"}))
    return rows
