import os

# Two host devices, so that sharding/vmap paths can be exercised on a CPU-only machine; and LLVM's
# optimisation passes off: the suite's time is XLA compilation (its programs run for milliseconds),
# which this makes about 1.7x faster (measured on a 2-core CPU). The library and benchmarks keep the
# default level.
os.environ.setdefault("XLA_FLAGS", "--xla_force_host_platform_device_count=2 --xla_backend_optimization_level=0")

import tempfile

import jax
import pytest

from fuzzyjax.config import LstsqConfig

# implicit rank promotion hides shape bugs, so every broadcast must be spelled out (as in equinox's conftest)
jax.config.update("jax_numpy_rank_promotion", "raise")

# One persistent compilation cache for the whole run, shared by the xdist workers (they inherit the
# variable from the controller, which imports this file first): many modules compile the same
# programs (the tiny CLI run, the fits of the small configs), and the jit caches are cleared between
# modules (below). A fresh folder per run, so a run never loads what an earlier checkout compiled.
if "FUZZYJAX_TESTS_JAX_CACHE" not in os.environ:
    os.environ["FUZZYJAX_TESTS_JAX_CACHE"] = tempfile.mkdtemp(prefix="fuzzyjax-tests-jax-cache-")
jax.config.update("jax_compilation_cache_dir", os.environ["FUZZYJAX_TESTS_JAX_CACHE"])
jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)

# the LS of the experiment configs (configs/*.yaml): the paper's per-rule robust fit
EXPERIMENT_LSTSQ = LstsqConfig(mode="local", ridge=1e-3, degree_penalty=0.0, huber_delta=1.345)


def pytest_collection_modifyitems(config, items):
    """Skip the tests marked ``cpu_only(reason)`` on another backend, giving the reason."""
    if jax.default_backend() == "cpu":
        return
    for item in items:
        marker = item.get_closest_marker("cpu_only")
        if marker is not None:
            item.add_marker(pytest.mark.skip(reason=f"CPU only: {marker.args[0]}"))


@pytest.fixture(autouse=True, scope="module")
def _drop_compiled_programs():
    """Free each test module's compiled programs when it ends: XLA:CPU maps memory for every
    program it compiles and the jit caches keep them all, so that the whole suite in one
    process reached Linux's default ``vm.max_map_count`` (65530 mappings), where the next
    compilation segfaulted (measured: ~63 000 mappings when ``test_train`` crashed)."""
    yield
    jax.clear_caches()


@pytest.fixture
def x64():
    """Run a test in float64 (the verification switch)."""
    with jax.enable_x64(True):
        yield


@pytest.fixture(scope="module")
def data_path(tmp_path_factory):
    """A tiny synthetic trial set on disk (``test_runner.tiny_trials``), for runner and CLI tests."""
    from test_runner import tiny_trials

    path = tmp_path_factory.mktemp("data") / "tiny.npz"
    tiny_trials().save(path)
    return path
