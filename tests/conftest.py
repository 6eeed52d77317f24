"""Test configuration: float64 on (the application's choice, docs/model.md §2) and strict
dtype promotion (an implicit int/float or float32/float64 mix in the code under test
raises instead of promoting silently); the test process ends as soon as pytest has
printed its summary (see `pytest_unconfigure`)."""

import os
import sys

import jax

jax.config.update("jax_enable_x64", True)
jax.config.update("jax_numpy_dtype_promotion", "strict")

import pytest  # noqa: E402

import ltsf_jax as lj  # noqa: E402

_EXIT_STATUS = []


@pytest.fixture(scope="session")
def params():
    """The paper's default parameters (docs/model.md §1)."""
    return lj.FormationParams()


def pytest_sessionfinish(session, exitstatus):
    _EXIT_STATUS.append(int(exitstatus))


@pytest.hookimpl(trylast=True)
def pytest_unconfigure(config):
    """Leave at once, with pytest's exit status, once everything is reported and written.

    The interpreter's own shutdown then frees each of the run's hundreds of compiled XLA
    programs in turn: the process stayed alive ~20 s after the summary. Only when pytest
    is the program (``pytest`` or ``python -m pytest``), not under ``pytest.main()``.
    """
    program = os.path.basename(sys.argv[0]) if sys.argv else ""
    if _EXIT_STATUS and (program.startswith("pytest") or sys.argv[0].endswith(os.path.join("pytest", "__main__.py"))):
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(_EXIT_STATUS[-1])
