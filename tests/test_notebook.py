"""examples/quickstart.ipynb runs top to bottom in a fresh kernel, in under two minutes.

Executed with nbclient, so the notebook cannot rot: every cell must run without an
error, the plots must be drawn, and the numbers it prints must say what its text says.
"""

import re
import time
from pathlib import Path

import pytest

nbformat = pytest.importorskip("nbformat")
nbclient = pytest.importorskip("nbclient")

NOTEBOOK = Path(__file__).resolve().parents[1] / "examples" / "quickstart.ipynb"


def _text(cell) -> str:
    return "".join(o.get("text", "") for o in cell.get("outputs", []) if o.output_type == "stream")


def test_the_quickstart_notebook_runs_and_shows_what_it_says(tmp_path, monkeypatch):
    monkeypatch.setenv("MPLBACKEND", "module://matplotlib_inline.backend_inline")
    nb = nbformat.read(NOTEBOOK, as_version=4)
    assert not any(c.get("outputs") for c in nb.cells if c.cell_type == "code"), (
        "commit the notebook without outputs"
    )
    client = nbclient.NotebookClient(
        nb, timeout=600, kernel_name="python3", resources={"metadata": {"path": str(tmp_path)}}
    )
    t0 = time.perf_counter()
    client.execute()
    wall = time.perf_counter() - t0
    assert wall < 120, f"the quickstart took {wall:.0f} s"

    code = [c for c in nb.cells if c.cell_type == "code"]
    out = "\n".join(_text(c) for c in code)
    returns = {
        name: float(v)
        for name, v in re.findall(
            r"^(paper's gains|tuned gains|CMA-ES).*return (-[\d.]+)$", out, flags=re.M
        )
    }
    assert set(returns) == {"paper's gains", "tuned gains", "CMA-ES"}, out
    # the tuned gains beat the paper's by far; 1,000 trials of CMA-ES land in between
    assert returns["tuned gains"] > returns["paper's gains"] + 20
    assert returns["tuned gains"] > returns["CMA-ES"] > returns["paper's gains"]
    figures = [o for c in code for o in c.outputs if "image/png" in o.get("data", {})]
    assert len(figures) == 2  # e_l^max against the trial, on a log axis, twice
    assert "trials" in _text(code[-2]) and "1000" in _text(code[-2])
