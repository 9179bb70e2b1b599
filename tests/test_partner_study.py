"""The study over the shared-control protocol: its grid, the configs of its points, its tables and
plot from constructed summaries and reading back finished points (a tiny real study is in
test_partner.py, beside the tiny protocol run whose compiled programs it shares)."""

import csv
import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest
import yaml
from test_partner import TINY, _fake_seed

from fuzzyjax.partner import report, study
from fuzzyjax.partner.config import PartnerConfig
from fuzzyjax.partner.study import StudyConfig
from fuzzyjax.schema import ConfigError, from_dict, load_config, to_dict
from fuzzyjax.stats import mcnemar, paired_difference


@pytest.fixture
def base(tmp_path):
    path = tmp_path / "base.yaml"
    path.write_text(yaml.safe_dump(to_dict(TINY)))
    return str(path)


def test_points_are_every_combination_first_axis_slowest(base, tmp_path):
    cfg = StudyConfig(base=base, grid=("demos_per_operator=[4, 8]", "fit.finetune.freeze=[[], [type_reduction]]"))
    got = study.points(cfg)
    assert got == [
        {"demos_per_operator": 4, "fit.finetune.freeze": []},
        {"demos_per_operator": 4, "fit.finetune.freeze": ["type_reduction"]},
        {"demos_per_operator": 8, "fit.finetune.freeze": []},
        {"demos_per_operator": 8, "fit.finetune.freeze": ["type_reduction"]},
    ]
    assert [study.label(p) for p in got][:2] == [
        "demos_per_operator=4,freeze=none",
        "demos_per_operator=4,freeze=type_reduction",
    ]
    config = study.point_config(
        StudyConfig(base=base, set=("episodes=3",), grid=cfg.grid, output=str(tmp_path)), got[1]
    )
    assert (config.demos_per_operator, config.fit.finetune.freeze, config.episodes) == (4, ("type_reduction",), 3)
    assert config.output == str(tmp_path / "demos_per_operator=4,freeze=type_reduction")
    assert config.validation_episodes == TINY.validation_episodes  # from the base


def test_bad_studies_name_the_key(base):
    with pytest.raises(ConfigError, match=r"^grid: needs at least one axis"):
        from_dict(StudyConfig, {"base": base})
    with pytest.raises(ConfigError, match=r"^grid\[0\]: 'episodes=3': the values must be a non-empty list"):
        from_dict(StudyConfig, {"base": base, "grid": ["episodes=3"]})
    with pytest.raises(ConfigError, match=r"^grid: an axis appears twice"):
        from_dict(StudyConfig, {"base": base, "grid": ["episodes=[1]", "episodes=[2]"]})
    cfg = from_dict(StudyConfig, {"base": base, "grid": ["perception.block_noise=[0.001, -0.002]"]})
    with pytest.raises(ConfigError, match=r"^perception\.block_noise: must be >= 0.*grid point block_noise=-0\.002"):
        study.run_study(cfg)  # every point is checked before any runs
    with pytest.raises(ConfigError, match=r"config file not found"):
        study.point_config(StudyConfig(base="missing.yaml", grid=("episodes=[1]",)), {"episodes": 1})


def _summary(rng, point_shift: float) -> dict:
    """A summary.json's contents for constructed per-episode measures of two models and alone."""
    models = ("it2pfmbl", "pfmb")
    seeds = [
        {phase: {"alone": _fake_seed(rng, 0.0), "it2pfmbl": _fake_seed(rng, point_shift), "pfmb": _fake_seed(rng, 0.1)}}
        for phase in ("test", "validation")
        for _ in range(3)
    ]
    test = [s for s in seeds if "test" in s]
    val = [s for s in seeds if "validation" in s]
    return report._plain(
        {
            "partner_model": "it2pfmbl",
            "test": report.phase_summary(test, "test", models),
            "validation": report.phase_summary(val, "validation", models),
        }
    )


def test_outputs_from_constructed_summaries(tmp_path):
    rng = np.random.default_rng(0)
    done = [({"demos_per_operator": n}, _summary(rng, 0.1 * n)) for n in (4, 8)]
    path = study.write_csv(tmp_path / "study.csv", done)
    with path.open() as f:
        table = list(csv.DictReader(f))
    assert len(table) == 2 * 2 * 3  # points x phases x conditions
    row = next(r for r in table if r["demos_per_operator"] == "8" and r["phase"] == "test" and r["condition"] == "pfmb")
    want = done[1][1]["test"]["conditions"]["pfmb"]["operator_effort_s"]
    assert float(row["operator_effort_s"]) == pytest.approx(want["mean"])
    assert float(row["operator_effort_s_low"]) == pytest.approx(want["boot_low"])

    text = study.study_markdown(done)
    assert sum(line.startswith("| 8 | ") for line in text.splitlines()) == 3
    paired = study.paired_markdown(done)
    line = next(x for x in paired.splitlines() if x.startswith("| 4 | it2pfmbl vs pfmb |"))
    t = done[0][1]["test"]["between"]["it2pfmbl_vs_pfmb"]["mcnemar"]["within_limit"]
    assert f"| {t['a_only']} / {t['b_only']} |" in line
    assert study.plot_study(tmp_path / "study.png", done).stat().st_size > 0


PHASES = ("test", "validation")


def _protocol_summary(rng, shift: float, seeds=(0, 1, 2)) -> tuple[dict, list[dict]]:
    """summary.json's contents (as read back) of a constructed run of two models, and its seeds."""
    models = ("it2pfmbl", "pfmb")
    config = dataclasses.replace(TINY, models=models, seeds=seeds)
    err = {"theta_rmse_rad": 0.1, "position_rmse_mm": [1.0] * 3, "velocity_rmse_mm_s": [1.0] * 3}
    runs = [
        {
            "seed": s,
            **{ph: {c: _fake_seed(rng, shift * (c != "alone")) for c in ("alone", *models)} for ph in PHASES},
            "tuning": {},
            "demonstrations": {},
            "trajectory": {m: {**err, "velocity_rms_mm_s": [2.0] * 3} for m in models},
        }
        for s in seeds
    ]
    runs[1]["test"]["it2pfmbl"]["operator_effort_s"][0] = np.nan  # null in the JSON
    summary = json.loads(json.dumps(report.summary({"seeds": runs, "wall_s": 1.0}, config), allow_nan=False))
    return summary, runs


def test_points_are_compared_with_the_first_on_the_same_episodes():
    rng = np.random.default_rng(2)
    (first, runs_first), (other, runs_other) = _protocol_summary(rng, 0.0), _protocol_summary(rng, 0.3)
    elsewhere, _ = _protocol_summary(rng, 0.3, seeds=(0, 1, 5))
    got = study.against_first(first, other, "it2pfmbl")
    assert got is not None
    pooled = lambda runs: np.concatenate([r["test"]["it2pfmbl"]["within_limit"] for r in runs])
    assert got["mcnemar"] == mcnemar(pooled(runs_other), pooled(runs_first))
    effort = lambda runs: np.array([np.nanmean(r["test"]["it2pfmbl"]["operator_effort_s"]) for r in runs])
    want = paired_difference(effort(runs_other), effort(runs_first))
    assert got["effort"]["mean_diff"] == pytest.approx(want["mean_diff"])
    assert got["effort"]["boot_low"] == pytest.approx(want["boot_low"])
    assert study.against_first(first, elsewhere, "it2pfmbl") is None  # other seeds: other episodes
    assert study.against_first(first, other, "ts") is None  # a condition the points do not have

    text = study.points_markdown([({"x": 0}, first), ({"x": 1}, other), ({"x": 2}, elsewhere)])
    line = next(x for x in text.splitlines() if x.startswith("| it2pfmbl | 1 |"))
    t = got["mcnemar"]
    assert f"| {t['a_only']} / {t['b_only']} | {t['p']:.3f} |" in line
    assert next(x for x in text.splitlines() if x.startswith("| it2pfmbl | 2 |")).endswith("| – | – | – | – |")
    assert sum(x.startswith("| alone | ") for x in text.splitlines()) == 2  # every condition, points after the first


def test_a_finished_point_is_read_back_only_for_its_own_config(tmp_path):
    folder = tmp_path / "point"
    folder.mkdir()
    (folder / "summary.json").write_text(json.dumps({"config": to_dict(TINY), "n_seeds": 2}))
    assert study._finished(folder, TINY) is None  # no run.json: the run did not finish
    (folder / "run.json").write_text("{}")
    assert study._finished(folder, TINY) == {"config": to_dict(TINY), "n_seeds": 2}
    assert study._finished(folder, from_dict(type(TINY), {**to_dict(TINY), "episodes": 3})) is None


def test_the_shipped_partner_configs_load():
    root = Path(__file__).parents[1]
    for name in ("partner", "partner_full", "partner_collisions"):
        load_config(PartnerConfig, root / "configs" / f"{name}.yaml")
    sizes = {
        "partner_study": 15,
        "partner_footprint": 8,
        "partner_study_cpu": 4,
        "partner_footprint_cpu": 4,
        "partner_footprint_confirm_cpu": 2,
    }
    for name, n in sizes.items():
        cfg = load_config(StudyConfig, root / "configs" / f"{name}.yaml")
        cfg = dataclasses.replace(cfg, base=str(root / cfg.base))
        grid = study.points(cfg)
        assert len(grid) == n and len({study.label(p) for p in grid}) == n
        for point in grid:
            study.point_config(cfg, point)
