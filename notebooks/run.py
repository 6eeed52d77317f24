"""Build and execute the notebooks: jupytext source (``NN_name.py``) -> executed ``NN_name.ipynb``.

Usage::

    python notebooks/run.py                       # all notebooks, smoke sizes (LTSF_SMOKE=1, default), into a temporary folder
    LTSF_SMOKE=0 python notebooks/run.py          # full size (the paper's settings): the committed copies
    LTSF_SMOKE=0 python notebooks/run.py 01       # notebook 01 only

Positional arguments select notebooks by name prefix. ``LTSF_SMOKE`` is passed to the
kernel through the environment; each notebook runs with ``notebooks/`` as its working
directory. A full-size run writes the executed notebook (outputs and figures) next to its
source, the committed copy; a smoke run writes into ``--output-dir`` or, by default, a new
temporary folder, so that it never replaces a full-size copy.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

import jupytext
import nbformat
from nbclient import NotebookClient

HERE = Path(__file__).resolve().parent


def sources(selection: list[str] | None = None) -> list[Path]:
    """The jupytext sources ``NN_*.py`` in ``notebooks/``, optionally filtered by name prefix."""
    paths = sorted(p for p in HERE.glob("[0-9][0-9]_*.py"))
    if selection:
        paths = [p for p in paths if any(p.stem.startswith(s) for s in selection)]
    return paths


def execute(source: Path, *, smoke: bool = True, timeout: int = 3600, write: bool = True,
            output_dir: Path | None = None) -> tuple[nbformat.NotebookNode, float]:
    """Convert ``source`` with jupytext, execute it with nbclient, optionally write the ``.ipynb``.

    The executed notebook goes next to ``source`` or into ``output_dir``.

    Returns the executed notebook and the wall time in seconds. Raises
    ``nbclient.exceptions.CellExecutionError`` on the first failing cell.
    """
    nb = jupytext.read(source)
    nb.metadata.setdefault("kernelspec", {"display_name": "Python 3", "language": "python", "name": "python3"})
    previous = os.environ.get("LTSF_SMOKE")
    os.environ["LTSF_SMOKE"] = "1" if smoke else "0"  # the kernel inherits this environment
    try:
        client = NotebookClient(nb, timeout=timeout, kernel_name="python3", resources={"metadata": {"path": str(source.parent)}})
        start = time.perf_counter()
        client.execute()
        elapsed = time.perf_counter() - start
    finally:
        if previous is None:
            os.environ.pop("LTSF_SMOKE", None)
        else:
            os.environ["LTSF_SMOKE"] = previous
    if write:
        target = (Path(output_dir) if output_dir else source.parent) / f"{source.stem}.ipynb"
        target.parent.mkdir(parents=True, exist_ok=True)
        jupytext.write(nb, target, fmt="ipynb")
    return nb, elapsed


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("notebooks", nargs="*", help="name prefixes (default: all), e.g. 01 02_testbed")
    parser.add_argument("--timeout", type=int, default=3600, help="per-cell timeout in seconds (default 3600)")
    parser.add_argument("--output-dir", type=Path, default=None, help="write the executed notebooks here (default: next to the sources)")
    args = parser.parse_args(argv)
    smoke = os.environ.get("LTSF_SMOKE", "1") == "1"
    if smoke and args.output_dir is None:  # the committed copies are the full-size runs: never overwrite them with a smoke run
        args.output_dir = Path(tempfile.mkdtemp(prefix="ltsf-notebooks-smoke-"))
    paths = sources(args.notebooks)
    if not paths:
        print(f"no notebook matches {args.notebooks}", file=sys.stderr)
        return 2
    for path in paths:
        print(f"{path.name}: executing (SMOKE = {smoke}) ...", flush=True)
        _, elapsed = execute(path, smoke=smoke, timeout=args.timeout, output_dir=args.output_dir)
        target = (args.output_dir or path.parent) / f"{path.stem}.ipynb"
        print(f"{path.name}: wrote {target} in {elapsed:.0f} s", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
