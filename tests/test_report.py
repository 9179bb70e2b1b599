"""The report outputs of the force protocols: per-axis and per-depth tables, trials.csv, the error
map, the learning curves from selection.json, run.json and the generated blocks of the docs."""

import csv
import dataclasses
import json
import logging
import re
from pathlib import Path

import numpy as np
import pytest

from fuzzyjax import cli, provenance
from fuzzyjax.force import docs, figures, report
from fuzzyjax.force.data import press_points
from fuzzyjax.sim.pressing.trials import Trials

SEEDS, TRIALS = 4, 9
LEVELS = np.repeat([0, 1, 2], 3)
PNG = b"\x89PNG"


def _condition(rng, offset: float) -> dict:
    """One condition of ``fuzzyjax.sweep.evaluate``'s output for SEEDS points: every key the
    writers read, per-axis and per-trial ones included (a third of the trials train each point)."""
    out = {}
    for prefix in ("", "level0/", "level1/", "level2/"):
        axis = 1.0 + offset + rng.uniform(0, 0.5, (SEEDS, 3))
        out[prefix + "srmse_axis"] = axis
        out[prefix + "srmse"] = axis.sum(1)
        out[prefix + "smae"] = 0.7 * axis.sum(1)
        out[prefix + "rrmse"] = 0.1 + 0.01 * offset + rng.uniform(0, 0.02, SEEDS)
    errors = rng.uniform(0.5, 1.5, (SEEDS, TRIALS)) + offset
    for s in range(SEEDS):
        errors[s, rng.choice(TRIALS, 3, replace=False)] = np.nan
    out["rmse_trial"] = errors
    return out


@pytest.fixture
def compare_results():
    rng = np.random.default_rng(0)
    return {
        name: {"clean": _condition(rng, off), "robust": _condition(rng, off + 0.5)}
        for name, off in (("lkv_paper", 2.0), ("ts", 0.5), ("it2pfmbl", 0.0))
    }


PRESSES = report.Presses(LEVELS, np.linspace(-0.04, 0.04, 2 * TRIALS).reshape(TRIALS, 2), (0.12, 0.08))


def test_compare_selection_table_counts_the_chosen_settings_and_rules(compare_results, tmp_path):
    picks = [({"degree": 1, "radius": 0.7}, 9), ({"degree": 0, "radius": 0.7}, 12), ({"degree": 1, "radius": 1.0}, 3)]
    selection = {"it2pfmbl/clean": [{"seed": s, "chosen": c, "n_rules": n} for s, (c, n) in enumerate(picks)]}
    written = report.write_compare(tmp_path, compare_results, {}, PRESSES, selection=selection)
    assert written.tables[-1] == "selection"
    table = (tmp_path / "tables" / "selection.md").read_text()
    assert "| it2pfmbl | clean | degree 0 (1), 1 (2); radius 0.7 (2), 1 (1) | 9 [3, 12] |" in table.splitlines()


def test_compare_writes_axes_depth_trials_and_error_map(compare_results, tmp_path):
    written = report.write_compare(tmp_path, compare_results, {}, PRESSES)
    assert written.tables == ["summary", "paired", "axes", "depth"]
    assert set(written.figures) == {"compare.png", "error_map.png"}
    summary = json.loads((tmp_path / "summary.json").read_text())
    for name, by_cond in compare_results.items():
        for cond, prefix in (("clean", ""), ("robust", "robust_")):
            res = by_cond[cond]
            for j, axis in enumerate("xyz"):
                v = res["srmse_axis"][:, j]
                assert summary[name][f"{prefix}srmse_{axis}_mean"] == pytest.approx(v.mean())
                assert summary[name][f"{prefix}srmse_{axis}_std"] == pytest.approx(v.std())
            for k, depth in enumerate(("shallow", "medium", "deep")):
                v = res[f"level{k}/rrmse"]
                assert summary[name][f"{prefix}rrmse_{depth}_mean"] == pytest.approx(v.mean())
    axes = (tmp_path / "tables" / "axes.md").read_text()
    z = compare_results["ts"]["robust"]["srmse_axis"][:, 2]
    assert re.search(rf"^\| ts \| robust \| .* \| {z.mean():.1f} ± {z.std():.1f} \|$", axes, re.M)
    pair = json.loads((tmp_path / "paired.json").read_text())
    d = (
        compare_results["it2pfmbl"]["clean"]["srmse_axis"][:, 1]
        - compare_results["lkv_paper"]["clean"]["srmse_axis"][:, 1]
    )
    assert pair["axes"]["lkv_paper"]["clean"]["y"]["mean_diff"] == pytest.approx(d.mean())
    assert f"| lkv_paper | clean | y | {d.mean():.2f} |" in axes
    depth = (tmp_path / "tables" / "depth.md").read_text()
    assert "RMS of the measured test force" in depth.splitlines()[0]
    deep = compare_results["it2pfmbl"]["clean"]["level2/rrmse"]
    row = next(line for line in depth.splitlines() if line.startswith("| it2pfmbl | clean |"))
    assert row.endswith(f"| {100 * deep.mean():.1f} ± {100 * deep.std():.1f} |")
    # summary.md holds every table, the docs tables one each
    md = (tmp_path / "summary.md").read_text()
    for name in written.tables:
        assert (tmp_path / "tables" / f"{name}.md").read_text() in md

    with open(tmp_path / "trials.csv") as f:
        rows = list(csv.DictReader(f))
    assert list(rows[0]) == ["model", "condition", "seed", *report.TRIAL_COLUMNS]
    tested = sum(int(np.isfinite(r["rmse_trial"]).sum()) for by in compare_results.values() for r in by.values())
    assert len(rows) == tested
    row = next(r for r in rows if r["model"] == "ts" and r["condition"] == "robust" and r["seed"] == "2")
    i = int(row["trial"])
    assert float(row["rmse"]) == pytest.approx(compare_results["ts"]["robust"]["rmse_trial"][2, i], rel=1e-5)
    assert (float(row["x"]), float(row["y"])) == pytest.approx(tuple(PRESSES.xy[i]), rel=1e-5)
    assert int(row["level"]) == LEVELS[i]
    assert (tmp_path / "error_map.png").read_bytes()[:4] == PNG


def test_error_map_averages_over_the_seeds_that_test_a_trial():
    e = np.array([[1.0, np.nan, np.nan], [3.0, 2.0, np.nan]])
    np.testing.assert_array_equal(figures._mean_over_tests(e), [2.0, 2.0, np.nan])


def test_compare_without_per_trial_errors_writes_no_map(compare_results, tmp_path):
    for by in compare_results.values():
        for res in by.values():
            del res["rmse_trial"]
    written = report.write_compare(tmp_path, compare_results, {}, PRESSES)
    assert set(written.figures) == {"compare.png"} and not (tmp_path / "trials.csv").exists()


# --- learning curves --------------------------------------------------------------------------

CANDIDATES = [{"degree": d, "ridge": r} for d in (0, 1) for r in (1e-3, 1e-1)]


def _entry(fraction, seed, cv, rmse, candidates=CANDIDATES):
    test = [{"rmse": v, "srmse": 10 * v, "smae": 5 * v, "nrmse": v / 10} for v in rmse]
    chosen = candidates[int(np.argmin(cv))]
    return {"fraction": fraction, "seed": seed, "chosen": chosen, "candidates": candidates, "cv_mse": cv, "test": test}


def _selection():
    """At every point CV prefers ridge 1e-1 for degree 1 and 1e-3 for degree 0, while the test score
    prefers the other ridge: the reader must follow CV."""
    out = {"pfmb": [], "lkv_paper": []}
    for fraction in (0.1, 0.5):
        for seed in range(3):
            base = 1.0 / fraction + seed
            cv = [1.0, 2.0, 3.0, 0.5]  # degree 0: ridge 1e-3; degree 1: ridge 1e-1
            rmse = [base, base - 0.5, base + 1.0, base + 2.0]  # test would pick the others
            out["pfmb"].append(_entry(fraction, seed, cv, rmse))
            out["lkv_paper"].append(_entry(fraction, seed, [2.0, 1.0], [base, base + 3], CANDIDATES[:2]))
    return out


def test_learning_curves_pick_each_degree_by_cv_not_by_test():
    curves = figures.learning_curves(_selection())
    assert set(curves["pfmb"]) == {0, 1} and set(curves["lkv_paper"]) == {0}
    fr, mean, std = curves["pfmb"][0]
    np.testing.assert_allclose(fr, [0.1, 0.5])
    np.testing.assert_allclose(mean, [10.0 + 1.0, 2.0 + 1.0])  # ridge 1e-3's rmse = base; seeds 0..2 average 1
    np.testing.assert_allclose(std, [np.std([0, 1, 2])] * 2)
    _, mean1, _ = curves["pfmb"][1]
    np.testing.assert_allclose(mean1, [13.0, 5.0])  # ridge 1e-1 (cv 0.5): base + 2, not base + 1
    np.testing.assert_allclose(curves["lkv_paper"][0][1], [14.0, 6.0])  # cv picks ridge 1e-1: base + 3
    srmse = figures.learning_curves(_selection(), metric="srmse")
    np.testing.assert_allclose(srmse["pfmb"][0][1], [110.0, 30.0])


def test_learning_curves_without_test_scores_are_skipped_with_a_note(tmp_path, caplog):
    rows = [
        {"model": m, "fraction": f, "seed": s, "n_train": 3, **dict.fromkeys(report.COLUMNS[4:], 1.0 + s)}
        for m in ("lkv_paper", "pfmb")
        for f in (0.1, 0.5)
        for s in range(3)
    ]
    selection = _selection()
    selection["pfmb"][0]["cv_mse"] = list(np.float32(selection["pfmb"][0]["cv_mse"]))  # as NumPy gives them
    written = report.write_fewshot(tmp_path, rows, {}, selection=selection)
    assert (tmp_path / "learning_curves.png").read_bytes()[:4] == PNG
    assert "learning_curves.png" in written.figures and written.tables == ["fewshot", "paired"]
    assert json.loads((tmp_path / "selection.json").read_text()) == selection

    for entries in selection.values():
        for e in entries:
            del e["test"]
    plain = tmp_path / "plain"
    plain.mkdir()
    with caplog.at_level(logging.INFO, logger="fuzzyjax"):
        written = report.write_fewshot(plain, rows, {}, selection=selection)
    assert not (plain / "learning_curves.png").exists() and "learning_curves.png" not in written.figures
    assert "no test scores per candidate" in caplog.text


def test_learning_curves_refuse_lists_of_different_lengths():
    bad = _selection()
    bad["pfmb"][0]["test"] = bad["pfmb"][0]["test"][:2]
    with pytest.raises(ValueError, match=r"^selection: pfmb at fraction 0.1, seed 0: 4 candidates, 4 CV scores, 2"):
        figures.learning_curves(bad)


def test_fewshot_table_and_trials_csv(tmp_path):
    rows = [
        {"model": m, "fraction": f, "seed": s, "n_train": round(9 * f), **dict.fromkeys(report.COLUMNS[4:], v + s)}
        for m, v in (("lkv_paper", 2.0), ("it2pfmbl", 1.0))
        for f in (0.34, 0.67)
        for s in range(2)
    ]
    errors = {
        m: np.where(np.arange(TRIALS)[None] < 3, np.nan, np.arange(4.0)[:, None]) for m in ("lkv_paper", "it2pfmbl")
    }
    report.write_fewshot(tmp_path, rows, {}, trial_errors=errors, presses=PRESSES)
    table = (tmp_path / "tables" / "fewshot.md").read_text().splitlines()
    assert table[2] == "| model | 0.34 (3) | 0.67 (6) |"
    assert table[5] == "| it2pfmbl | 1.50 ± 0.50 | 1.50 ± 0.50 |"
    with open(tmp_path / "trials.csv") as f:
        got = list(csv.DictReader(f))
    assert list(got[0]) == ["model", "fraction", "seed", *report.TRIAL_COLUMNS]
    assert len(got) == 2 * 4 * (TRIALS - 3)
    last = got[-1]  # it2pfmbl's fourth point: fraction 0.67, seed 1, rmse 3
    assert (last["model"], last["fraction"], last["seed"], last["rmse"]) == ("it2pfmbl", "0.67", "1", "3")


def test_press_points_are_the_first_contact():
    t = np.arange(20)
    x = np.zeros((2, 20, 3), np.float32)
    x[..., 0] = 0.001 * t  # scanning in x
    x[0, :, 2] = np.where(t >= 5, -0.001, 0.002)  # contact from sample 5
    x[1, :, 2] = 0.002  # never in contact
    z = np.zeros_like(x)
    trials = Trials(x=x + 1e-4, v=z, force=z, depth_level=np.array([0, 1]), dt=0.01, contact_force=z, material={})
    # measured x without ground truth; with it, the exact kinematics
    np.testing.assert_allclose(press_points(trials), [[0.0051, 0.0001], [0.0001, 0.0001]], rtol=1e-5)
    exact = dataclasses.replace(trials, x_true=x, v_true=z)
    np.testing.assert_allclose(press_points(exact), [[0.005, 0.0], [0.0, 0.0]], atol=1e-7)


# --- run.json and the generated blocks of a document ------------------------------------------


def test_run_record_and_its_provenance_line(tmp_path):
    record = provenance.run_record("compare", 150.0, "fuzzyjax compare configs/compare.yaml", ["summary"], {})
    for key in ("fuzzyjax_version", "jax_version", "backend", "device_kind", "device_count", "date_utc"):
        assert record[key] not in (None, "")
    assert re.fullmatch(r"\d{4}-\d\d-\d\dT\d\d:\d\d:\d\dZ", record["date_utc"])
    assert record["git_commit"] is None or re.fullmatch(r"[0-9a-f]{40}", record["git_commit"])
    assert provenance.git_state(tmp_path) == (None, None)  # not a checkout: no git call at all
    line = provenance.provenance_line(record | {"git_commit": "0123456789abcdef", "git_dirty": False})
    assert line.startswith("*Run: fuzzyjax ") and line.endswith("`fuzzyjax compare configs/compare.yaml`.*")
    assert "commit `0123456789`," in line and "2.5 min wall" in line and "\n" not in line
    assert "no git commit" in provenance.provenance_line(record | {"git_commit": None})
    # a run that reused models of an interrupted try names them and their time beside its own
    again = provenance.run_record("compare", 5.0, "c", [], {}, reused={"ts": 600.0, "pfmb": 1380.0})
    assert "5 s wall (and 33.0 min in earlier tries: ts, pfmb);" in provenance.provenance_line(again)
    # and where they ran, when the try recorded it
    on = {"ts": "gpu (NVIDIA H200)", "pfmb": "cpu (cpu)"}
    moved = provenance.run_record("compare", 5.0, "c", [], {}, reused={"ts": 600.0, "pfmb": 1380.0}, reused_on=on)
    want = "(and 33.0 min in earlier tries: ts on gpu (NVIDIA H200); pfmb on cpu (cpu));"
    assert want in provenance.provenance_line(moved)
    assert provenance.command_line(["/usr/bin/fuzzyjax", "compare", "a b.yaml"]) == "fuzzyjax compare 'a b.yaml'"


RUN = {
    "protocol": "compare",
    "fuzzyjax_version": "0.1.0",
    "git_commit": "abcdef0123456789",
    "git_dirty": False,
    "jax_version": "0.10.2",
    "backend": "cpu",
    "device_kind": "cpu",
    "device_count": 1,
    "cpu_count": 2,
    "date_utc": "2026-12-18T10:00:00Z",
    "command": "fuzzyjax compare configs/compare.yaml",
    "wall_s": 12.0,
}


def _results(root: Path) -> Path:
    """A finished compare folder under ``root`` with two tables and a figure."""
    folder = root / "results" / "compare"
    provenance.write_tables(folder, {"summary": "| a |\n|---|\n| 1 |\n", "depth": "caption\n\n| b |\n|---|\n| 2 |\n"})
    (folder / "compare.png").write_bytes(PNG)
    provenance.write_run(folder, RUN | {"tables": ["summary", "depth"], "figures": {"compare.png": "The bars"}})
    return folder


DOC = """# Results

Some prose.

<!-- table: results/compare/summary -->
<!-- end table -->

More prose.

<!-- table: results/compare/depth -->
old, hand-typed
<!-- end table -->

<!-- table: results/compare/figures -->
<!-- end table -->
"""


def test_blocks_are_regenerated_idempotently_and_stale_ones_detected(tmp_path):
    folder = _results(tmp_path)
    doc = tmp_path / "docs" / "results.md"
    doc.parent.mkdir()
    doc.write_text(DOC)
    assert docs.update(doc, root=tmp_path, check=True) == [
        "results/compare/summary",
        "results/compare/depth",
        "results/compare/figures",
    ]
    assert doc.read_text() == DOC  # --check leaves the file alone
    assert len(docs.update(doc, root=tmp_path)) == 3
    text = doc.read_text()
    line = provenance.provenance_line(RUN)
    assert f"<!-- table: results/compare/summary -->\n{line}\n\n| a |\n|---|\n| 1 |\n\n<!-- end table -->" in text
    assert "old, hand-typed" not in text and "Some prose.\n" in text and "More prose." in text
    assert "![The bars](../results/compare/compare.png)" in text  # relative to the document
    assert docs.update(doc, root=tmp_path) == [] and doc.read_text() == text  # idempotent
    assert docs.update(doc, root=tmp_path, check=True) == []

    (folder / "tables" / "depth.md").write_text("caption\n\n| b |\n|---|\n| 3 |\n")  # a new run's table
    assert docs.update(doc, root=tmp_path, check=True) == ["results/compare/depth"]
    assert doc.read_text() == text


def test_report_cli_check_and_missing_results(tmp_path, capsys, monkeypatch):
    _results(tmp_path)
    doc = tmp_path / "results.md"
    doc.write_text(DOC)
    monkeypatch.chdir(tmp_path)  # marker paths are relative to the working directory
    assert cli.main(["report", str(doc), "--check"]) == 1
    assert "stale: results/compare/summary, results/compare/depth" in capsys.readouterr().err
    assert cli.main(["report", str(doc)]) == 0
    assert cli.main(["report", str(doc), "--check"]) == 0
    capsys.readouterr()

    doc.write_text(DOC + "\n<!-- table: results/fewshot/paired -->\n<!-- end table -->\n")
    assert cli.main(["report", str(doc)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [
        "fuzzyjax report: error: results/fewshot: results not found; "
        "make them with `fuzzyjax sweep configs/fewshot.yaml`"
    ]
    doc.write_text("<!-- table: results/compare_causal/axes -->\n<!-- end table -->\n")
    assert cli.main(["report", str(doc)]) == 2
    assert capsys.readouterr().err.strip() == (
        "fuzzyjax report: error: results/compare_causal: results not found; "
        "make them with `fuzzyjax compare configs/compare.yaml --set output=results/compare_causal`"
    )
    doc.write_text("<!-- table: results/compare/axes -->\n<!-- end table -->\n")
    assert cli.main(["report", str(doc)]) == 2
    assert capsys.readouterr().err.strip() == (
        "fuzzyjax report: error: results/compare: no table 'axes' (it has: summary, depth, figures); "
        "make it with `fuzzyjax compare configs/compare.yaml`"
    )
    (tmp_path / "results" / "compare" / "run.json").unlink()
    doc.write_text(DOC)
    assert cli.main(["report", str(doc)]) == 2
    assert "results/compare: no run.json, so no finished run; make them with" in capsys.readouterr().err


def test_only_regenerates_the_blocks_of_the_folders_named(tmp_path, capsys, monkeypatch):
    _results(tmp_path)
    stale_fewshot = "<!-- table: results/fewshot/paired -->\nkept as it stands\n<!-- end table -->\n"
    doc = tmp_path / "results.md"
    doc.write_text(DOC + "\n" + stale_fewshot)
    monkeypatch.chdir(tmp_path)
    # results/fewshot is missing: without --only that is an error, with --only results/compare it is left alone
    assert cli.main(["report", str(doc)]) == 2
    capsys.readouterr()
    assert cli.main(["report", str(doc), "--only", "results/compare"]) == 0
    text = doc.read_text()
    assert stale_fewshot in text and "old, hand-typed" not in text and provenance.provenance_line(RUN) in text
    assert cli.main(["report", str(doc), "--check", "--only", "results/compare"]) == 0
    capsys.readouterr()
    assert cli.main(["report", str(doc), "--only", "results/other"]) == 2
    assert capsys.readouterr().err.strip() == (
        f"fuzzyjax report: error: --only: {doc} has no table of results/other "
        "(it has: results/compare, results/fewshot)"
    )
    assert doc.read_text() == text


def test_malformed_markers_are_refused(tmp_path):
    _results(tmp_path)
    doc = tmp_path / "doc.md"
    doc.write_text("a\n<!-- table: results/compare/summary -->\nno end\n")
    with pytest.raises(ValueError, match=r"doc.md:2: table marker without its <!-- end table -->"):
        docs.update(doc, root=tmp_path)
    nested = "<!-- table: results/compare/summary -->\n<!-- table: results/compare/depth -->\n<!-- end table -->\n"
    doc.write_text(nested)
    with pytest.raises(ValueError, match=r"doc.md:2: table marker without"):
        docs.update(doc, root=tmp_path)
    doc.write_text("<!-- table: summary -->\n<!-- end table -->\n")
    with pytest.raises(ValueError, match=r"expected FOLDER/NAME"):
        docs.update(doc, root=tmp_path)
    with pytest.raises(ValueError, match=r"nowhere.md: document not found"):
        docs.update(tmp_path / "nowhere.md")


def test_the_results_doc_names_only_tables_the_protocols_write():
    text = (Path(__file__).parents[1] / "docs" / "results.md").read_text()
    refs = [m.group("ref") for m in docs._BLOCK.finditer(text)]
    assert len(refs) == len(docs._OPEN.findall(text)) > 0  # every marker has its end
    for ref in refs:
        folder, _, name = ref.rpartition("/")
        protocol = docs._protocol_of(folder, name)
        assert protocol is not None and name in (*docs.TABLES[protocol], docs.FIGURES), ref
