"""An interrupted sweep or comparison picks up at the model it was working on
(:mod:`fuzzyjax.partial`), and ends with the results of an uninterrupted run."""

import json

import numpy as np
import pytest

from fuzzyjax.force import protocols
from fuzzyjax.force.config import CompareConfig, FewshotConfig
from fuzzyjax.partial import Partial, clear, fingerprint
from fuzzyjax.schema import from_dict

SIMULATE = "configs/pressing_small.yaml"


def test_a_model_is_kept_only_whole_and_for_its_own_fingerprint(tmp_path):
    key = fingerprint({"a": 1}, np.arange(3.0))
    assert key != fingerprint({"a": 2}, np.arange(3.0)) and key != fingerprint({"a": 1}, np.arange(3.0) + 1)
    store = Partial(tmp_path, key)
    arrays = {"rmse": np.array([1.0, np.nan]), "level0/srmse": np.ones((2, 3), np.float32)}
    store.save("kv", arrays, {"seconds": 1.5, "chosen": [{"ridge": np.float32(0.1)}]})
    got, meta = store.load("kv")
    assert set(got) == set(arrays) and np.array_equal(got["rmse"], arrays["rmse"], equal_nan=True)
    assert got["level0/srmse"].dtype == np.float32
    assert meta == {"seconds": 1.5, "chosen": [{"ridge": float(np.float32(0.1))}]}
    assert Partial(tmp_path, "other").load("kv") is None  # another config or data
    (tmp_path / "partial" / "kv.npz").write_bytes(b"truncated")
    assert store.load("kv") is None
    (tmp_path / "partial" / "kv.json").write_text("{")
    assert store.load("kv") is None and store.load("never") is None
    clear(tmp_path)
    assert not (tmp_path / "partial").exists()


def _interrupt_then_resume(monkeypatch, run, cfg, models: list[str]) -> list[list[str]]:
    """Run ``run(cfg)`` with Ctrl-C as the second model starts, then again; the models fitted in each try."""
    real_spec, tries = protocols.model_spec, []

    def spec_of(interrupt: str | None, fitted: list[str]):
        def spec(name, fit):
            if name == interrupt:
                raise KeyboardInterrupt
            fitted.append(name)
            return real_spec(name, fit)

        return spec

    for interrupt in (models[1], None):
        tries.append([])
        monkeypatch.setattr(protocols, "model_spec", spec_of(interrupt, tries[-1]))
        if interrupt is None:
            run(cfg)
        else:
            with pytest.raises(KeyboardInterrupt):
                run(cfg)
    return tries


@pytest.mark.parametrize("protocol", ["fewshot", "compare"])
def test_an_interrupted_run_resumes_at_its_model_and_matches_an_uninterrupted_one(
    protocol, data_path, tmp_path, monkeypatch
):
    models = ["lkv_paper", "kv"]
    data = {"path": str(data_path), "simulate": SIMULATE}
    fit = {"clustering": {"n_rules": 2}}
    if protocol == "fewshot":
        sweep = {"fractions": [0.5], "seeds": 2, "models": models, "select": None}
        make = lambda out: from_dict(FewshotConfig, {"data": data, "fit": fit, "sweep": {**sweep, "output": str(out)}})
        run, result = protocols.run_fewshot, "points.csv"
    else:
        base = {"data": data, "fit": fit, "seeds": 2, "models": models, "select": None}
        make = lambda out: from_dict(CompareConfig, {**base, "output": str(out)})
        run, result = protocols.run_compare, "summary.json"
    whole = tmp_path / "whole"
    run(make(whole))
    moved = tmp_path / "resumed"
    first, second = _interrupt_then_resume(monkeypatch, run, make(moved), models)
    assert first == ["lkv_paper"] and second == ["kv"]  # the finished model is not fitted again
    assert (moved / result).read_text() == (whole / result).read_text()
    assert not (moved / "partial").exists() and (moved / "run.json").exists()
    timing = json.loads((moved / "timing.json").read_text())
    assert set(models) <= set(timing)
