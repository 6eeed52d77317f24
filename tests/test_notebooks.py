"""Every notebook executes top to bottom at smoke sizes without error.

Each jupytext source ``notebooks/NN_*.py`` is converted and run in a fresh kernel with
``LTSF_SMOKE=1`` by the same function as ``notebooks/run.py``; nothing is written (the
committed ``.ipynb`` are regenerated with ``python notebooks/run.py``). All three run
with ``-m slow`` (25 s to 2.5 minutes each; the APIs they call are covered by the other
tests); the default set checks that the sources are there and named as the README says.
"""

import importlib.util
from pathlib import Path

import pytest

pytest.importorskip("jupytext")
pytest.importorskip("nbclient")
pytest.importorskip("ipykernel")
pytest.importorskip("ipywidgets")

NOTEBOOKS = Path(__file__).resolve().parents[1] / "notebooks"
TIMEOUT_S = 600  # per cell; a smoke notebook takes 30-100 s in all


def _runner():
    spec = importlib.util.spec_from_file_location("notebooks_run", NOTEBOOKS / "run.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


RUN = _runner()
SOURCES = RUN.sources()


def test_all_notebooks_found():
    assert [p.stem for p in SOURCES] == ["01_reproduce_paper", "02_testbed", "03_explore"]


FAST: set[str] = set()  # 02 takes 25 s, 01 and 03 1.5-2.5 minutes each at smoke size on 2 cores: `-m slow`


@pytest.mark.parametrize("source", [pytest.param(p, marks=() if p.stem in FAST else pytest.mark.slow) for p in SOURCES],
                         ids=[p.stem for p in SOURCES])
def test_notebook_executes_in_smoke_mode(source):
    nb, _ = RUN.execute(source, smoke=True, timeout=TIMEOUT_S, write=False)  # raises CellExecutionError on failure
    outputs = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])]
    assert not [o for o in outputs if o.get("output_type") == "error"]
    assert any("image/png" in o.get("data", {}) for o in outputs), "a notebook should draw at least one figure"
    smoke_lines = [o.get("text", "") for o in outputs if o.get("output_type") == "stream" and "SMOKE = " in o.get("text", "")]
    assert smoke_lines and all("SMOKE = True" in s for s in smoke_lines)
