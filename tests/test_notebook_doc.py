"""docs/notebook.ipynb runs as shipped, in a real Jupyter kernel (nbclient + ipykernel), and
shows what it says: the graph as SVG, the run as an HTML table, buffers as PNG.

Skips when nbclient, nbformat or ipykernel are missing (the ``test`` extra installs them) or
when a kernel cannot start.
"""

from __future__ import annotations

import base64
import io
import shutil
from pathlib import Path

import pytest
from PIL import Image

nbformat = pytest.importorskip("nbformat")
nbclient = pytest.importorskip("nbclient")
pytest.importorskip("ipykernel")

DOCS = Path(__file__).parent.parent / "docs"


def _kernel_starts() -> None:
    """Skip unless a python3 kernel starts here (only starting is excused: a kernel that dies
    while running the notebook fails the test)."""
    from jupyter_client.manager import start_new_kernel

    try:
        km, kc = start_new_kernel(kernel_name="python3", startup_timeout=120)
    except Exception as exc:  # noqa: BLE001 - jupyter_client raises several kinds
        pytest.skip(f"no Jupyter kernel could start: {type(exc).__name__}: {exc}")
    kc.stop_channels()
    km.shutdown_kernel(now=True)


def test_shipped_notebook_has_no_outputs():
    nb = nbformat.read(DOCS / "notebook.ipynb", as_version=4)
    code = [c for c in nb.cells if c.cell_type == "code"]
    assert code and all(not c.outputs and c.execution_count is None for c in code)  # cleared in git


def test_notebook_runs_and_displays(tmp_path):
    # A copy beside a copy of the graphs, so the run writes nothing into the checkout.
    (tmp_path / "docs").mkdir()
    shutil.copytree(DOCS.parent / "graphs", tmp_path / "graphs")
    nb = nbformat.read(DOCS / "notebook.ipynb", as_version=4)
    _kernel_starts()
    client = nbclient.NotebookClient(nb, timeout=600, kernel_name="python3",
                                     resources={"metadata": {"path": str(tmp_path / "docs")}})
    client.execute()  # raises CellExecutionError, with the cell and its traceback, if a cell fails

    cells = [c for c in nb.cells if c.cell_type == "code"]
    shown = [{k for o in c.outputs for k in o.get("data", {})} for c in cells]
    assert "image/svg+xml" in shown[0]  # the graph
    assert "text/html" in shown[1]  # the run's table
    table = next(o for o in cells[1].outputs if "text/html" in o.get("data", {}))["data"]["text/html"]
    assert table.count("<img ") >= 4 and "peak memory" in table
    text = "".join(o.get("text", "") for o in cells[2].outputs)
    assert text.startswith("RunResult('deferred': 8 ran in ") and len(text) < 300
    for i in (3, 4, 5):  # normal, depth, object ids as pictures
        data = next(o for o in cells[i].outputs if "image/png" in o.get("data", {}))["data"]
        png = Image.open(io.BytesIO(base64.b64decode(data["image/png"])))
        assert png.size == (160, 120)
        assert "text/html" in data and "data:image/png;base64," in data["text/html"]
    assert "image/svg+xml" in shown[6]  # the run drawn by status
    assert "text/html" in shown[7]  # the re-run (its assert on what ran passed)
    assert "image/png" in shown[8] and "image/png" in shown[9]
    assert "application/vnd.jupyter.widget-view+json" in shown[10]  # the sliders (their assert passed)
    errors = [o for c in cells for o in c.outputs if o.get("output_type") == "error"]
    assert errors == []
