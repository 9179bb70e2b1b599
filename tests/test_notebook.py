"""notebooks/quickstart.ipynb runs from top to bottom (its settings are already tiny)."""

from pathlib import Path

import pytest

# the test extras hold both; a machine without them (the GPU image) skips this slow test instead of
# failing the whole run's collection
nbclient = pytest.importorskip("nbclient")
nbformat = pytest.importorskip("nbformat")

NOTEBOOK = Path(__file__).parents[1] / "notebooks" / "quickstart.ipynb"


# 46 s in a fresh kernel (imports, simulation, fit); tests/test_readme.py runs the same calls by default
@pytest.mark.slow
def test_quickstart_notebook_runs_and_writes_a_recording(tmp_path):
    nb = nbformat.read(NOTEBOOK, as_version=4)
    nbclient.NotebookClient(
        nb, timeout=300, kernel_name="python3", resources={"metadata": {"path": str(tmp_path)}}
    ).execute()
    assert (tmp_path / "quickstart.rrd").stat().st_size > 0
    outputs = [o for cell in nb.cells if cell.cell_type == "code" for o in cell.outputs]
    assert any(o.get("output_type") == "display_data" and "image/png" in o.get("data", {}) for o in outputs)
