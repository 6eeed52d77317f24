"""Test configuration: float64 on (the application's choice, docs/model.md §2) and strict
dtype promotion (an implicit int/float or float32/float64 mix in the code under test
raises instead of promoting silently)."""

import jax

jax.config.update("jax_enable_x64", True)
jax.config.update("jax_numpy_dtype_promotion", "strict")

import pytest  # noqa: E402

import ltsf_jax as lj  # noqa: E402


@pytest.fixture(scope="session")
def params():
    """The paper's default parameters (docs/model.md §1)."""
    return lj.FormationParams()
