import os

# two host devices so that sharding/vmap paths can be exercised on a CPU-only machine
os.environ.setdefault("XLA_FLAGS", "--xla_force_host_platform_device_count=2")

import jax  # noqa: E402
import pytest  # noqa: E402


@pytest.fixture
def x64():
    """Run a test in float64 (the verification switch)."""
    with jax.enable_x64(True):
        yield
