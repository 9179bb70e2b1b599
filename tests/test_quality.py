"""The model-quality benchmark: its data sets against independent computations, the report's
verdicts, and a tiny end-to-end run."""

import importlib.util
import math

import numpy as np
import pytest

from benchmarks import quality
from benchmarks import quality_problems as qp


def _euler_mackey_glass(t_end: int, dt: float) -> np.ndarray:
    """x at t = 0..t_end by explicit Euler in plain Python, the delay an exact number of steps."""
    lag, per_unit, n = round(17 / dt), round(1 / dt), round(t_end / dt)
    x = [0.0] * (n + 1)
    x[0] = 1.2
    for i in range(n):
        xd = x[i - lag] if i >= lag else 0.0
        x[i + 1] = x[i] + dt * (0.2 * xd / (1 + xd**10) - 0.1 * x[i])
    return np.array(x[::per_unit])


def test_mackey_glass_matches_a_fine_euler_integration():
    x = qp.mackey_glass_series(1123)
    assert x.shape == (1124,) and 0.2 < x.min() and x.max() < 1.4  # the series' known band
    # RK4 at dt = 0.1 with interpolated half-step delays against Euler 200x finer: measured 1.0e-3
    ref = _euler_mackey_glass(200, 5e-4)
    assert np.max(np.abs(x[:201] - ref)) < 2e-3
    p = qp.mackey_glass()
    # the first pair is t = 118: [x(100), x(106), x(112), x(118)] -> x(124)
    np.testing.assert_allclose(p.z_train[0], ref[[100, 106, 112, 118]], atol=2e-3)
    assert abs(p.y_train[0] - ref[124]) < 2e-3


def test_mackey_glass_pairs_follow_the_protocol():
    p = qp.mackey_glass()
    assert p.z_train.shape == p.z_test.shape == (500, 4) and p.y_train.shape == p.y_test.shape == (500,)
    z = np.concatenate([p.z_train, p.z_test])
    y = np.concatenate([p.y_train, p.y_test])
    np.testing.assert_array_equal(z[6:, 3], y[:-6])  # target = x(t + 6), last input = x(t)
    np.testing.assert_array_equal(z[6:, :3], z[:-6, 1:])  # inputs 6 apart
    np.testing.assert_array_equal(p.groups_train, np.repeat(np.arange(10), 50))
    assert all(a.dtype == np.float64 for a in p.arrays()[:4])


def test_narendra_pairs_follow_the_recursion():
    p = qp.narendra(seed=3)
    assert p.z_train.shape == (1000, 3) and p.z_test.shape == (500, 3)
    for z, y in ((p.z_train, p.y_train), (p.z_test, p.y_test)):
        y0, y1, u = z.T
        np.testing.assert_allclose(y, y0 * y1 * (y0 + 2.5) / (1 + y0**2 + y1**2) + u, rtol=0, atol=1e-12)
        np.testing.assert_array_equal(z[1:, 0], y[:-1])  # y(k+1) is the next pair's y(k)
        np.testing.assert_array_equal(z[1:, 1], z[:-1, 0])
    assert np.all(np.abs(p.z_train[:, 2]) <= 2) and p.z_train[:, 2].std() > 1  # uniform in [-2, 2]
    np.testing.assert_allclose(p.z_test[:, 2], np.sin(2 * np.pi * np.arange(1, 501) / 25), atol=1e-15)
    assert not np.allclose(p.z_train, qp.narendra(seed=4).z_train)  # the seed drives the input


def test_friedman_is_sklearns_formula():
    from sklearn.datasets import make_friedman1

    p = qp.friedman1(seed=5)
    z, y = make_friedman1(n_samples=3000, n_features=10, noise=1.0, random_state=5)
    np.testing.assert_array_equal(np.concatenate([p.z_train, p.z_test]), z)
    np.testing.assert_array_equal(np.concatenate([p.y_train, p.y_test]), y)
    f = 10 * np.sin(np.pi * z[:, 0] * z[:, 1]) + 20 * (z[:, 2] - 0.5) ** 2 + 10 * z[:, 3] + 5 * z[:, 4]
    noise = y - f
    assert abs(noise.mean()) < 0.1 and 0.95 < noise.std() < 1.05  # N(0, 1) noise, nothing else
    np.testing.assert_array_equal(p.groups_train, np.arange(1000))


def test_diabetes_split_is_seeded_and_standardised_on_train():
    a, b = qp.diabetes(seed=0), qp.diabetes(seed=1)
    assert a.z_train.shape == (309, 10) and a.z_test.shape == (133, 10)
    np.testing.assert_allclose(a.z_train.mean(0), 0, atol=1e-12)
    np.testing.assert_allclose(a.z_train.std(0), 1, atol=1e-12)
    np.testing.assert_array_equal(qp.diabetes(seed=0).y_test, a.y_test)
    assert not np.array_equal(a.y_test, b.y_test)
    from sklearn.datasets import load_diabetes

    y = load_diabetes().target
    np.testing.assert_array_equal(np.sort(np.concatenate([a.y_train, a.y_test])), np.sort(y))


def test_anfis_gets_the_inputs_its_grid_can_afford():
    from benchmarks.quality_peers import _anfis_inputs

    p = qp.friedman1()
    # 1000 samples: 2^5 rules x 6 consequents = 192 parameters (2^6 x 7 = 448 is too many)
    np.testing.assert_array_equal(_anfis_inputs(p.z_train, p.y_train), [0, 1, 2, 3, 4])
    mg = qp.mackey_glass()
    np.testing.assert_array_equal(_anfis_inputs(mg.z_train, mg.y_train), [0, 1, 2, 3])


def test_summary_names_the_winner_and_the_ratio():
    rows = [
        quality.Row("A", "default", 0.10, 1.0, ""),
        quality.Row("A", "krr", 0.20, 1.0, ""),
        quality.Row("A", "gbr", 0.40, 1.0, ""),
        quality.Row("A", "selected", 0.30, 1.0, ""),
        quality.Row("B", "default", 0.30, 1.0, ""),
        quality.Row("B", "poly", 0.25, 1.0, ""),
    ]
    (a, a2, b) = quality.summary(rows)  # every fuzzyjax row on its own, never the better of them
    assert a == ("A", "fuzzyjax default 0.1", "KernelRidge RBF 0.2", "yes", "0.500")
    assert a2 == ("A", "fuzzyjax selected 0.3", "KernelRidge RBF 0.2", "no", "1.500")
    assert b == ("B", "fuzzyjax default 0.3", "polynomial ridge 0.25", "no", "1.200")
    assert quality.nrmse(np.array([1.0, -1.0]), np.array([2.0, 0.0])) == pytest.approx(1.0)


def test_unknown_model_is_refused():
    with pytest.raises(SystemExit) as err:
        quality.parse_args(["--models", "default,nope"])
    assert err.value.code == 2


@pytest.mark.slow
def test_tiny_run_writes_every_requested_row(tmp_path):
    models = ["default", "krr", "gbr", "poly"] + (["anfis"] if importlib.util.find_spec("anfis_toolbox") else [])
    out = tmp_path / "quality.md"
    # two problems (a time series with blocks, an iid 10-input set): each fuzzyjax fit compiles anew
    rows = quality.main(
        ["--size", "tiny", "--problems", "mackey_glass,friedman1", "--models", ",".join(models), "--out", str(out)]
    )
    assert [(r.problem, r.model) for r in rows] == [(p, m) for p in ("Mackey–Glass", "Friedman #1") for m in models]
    assert all(math.isfinite(r.nrmse) and 0 < r.nrmse < 2 and r.fit_s > 0 for r in rows)
    text = out.read_text()
    import jax

    assert "`python -m benchmarks.quality --size tiny " in text and f"jax {jax.__version__}" in text
    assert "CPU cores" in text and "Size tiny" in text
    for r in rows:
        assert f"| {r.problem} | {quality._label(r.model)} | {quality.fmt(r.nrmse)} |" in text
    assert "| Mackey–Glass | published | 0.007 |" in text
    assert "| Mackey–Glass | fuzzyjax default " in text.split("Per problem")[1]
