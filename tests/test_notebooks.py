"""The research notebooks (jupytext percent sources) run top to bottom at small sizes."""

from pathlib import Path

import jupytext
import pytest
from nbclient import NotebookClient

NOTEBOOKS = sorted((Path(__file__).parent.parent / "notebooks").glob("[0-9]*.py"))
# What each notebook must show: text its outputs print, and how many figures.
EXPECT = {
    "01_reproduce_paper.py": (["holds", "paper"], 1),
    "02_gradient_design.py": (["finite difference", "hard-mode J"], 1),
    "03_batch_tradeoff.py": (["runs;", "valid separations;", "'strike':", "deg,"], 1),
    "04_robust_design.py": (["the largest elasticity is", "p90 margin", "across"], 2),
    "05_graded_design.py": (["graded over best uniform", "the catalogue over graded"], 2),
    "06_launch_and_gaskets.py": (["the constant push", "graded + push over graded alone"], 1),
}


def test_every_notebook_has_expectations():
    assert sorted(p.name for p in NOTEBOOKS) == sorted(EXPECT)


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.name)
@pytest.mark.slow
def test_notebook_runs_and_shows_its_results(path, tmp_path, monkeypatch):
    nb = jupytext.read(path)
    monkeypatch.setenv("SEPJAX_NOTEBOOK_SMALL", "1")
    NotebookClient(
        nb, timeout=300, kernel_name="python3", resources={"metadata": {"path": str(tmp_path)}}
    ).execute()
    outputs = [o for c in nb.cells for o in c.get("outputs", [])]
    assert not any(o.get("output_type") == "error" for o in outputs)
    text = "".join(o.get("text", "") for o in outputs if o.get("output_type") == "stream")
    words, figures = EXPECT[path.name]
    for w in words:
        assert w in text, f"{path.name} printed no {w!r}"
    n_png = sum("image/png" in o.get("data", {}) for o in outputs)
    assert n_png >= figures
