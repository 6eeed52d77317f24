"""`ltsf_jax.backend`: the XLA flag is set before JAX starts and refused after."""

import os
import subprocess
import sys
import warnings

import jax.numpy as jnp
import pytest

from ltsf_jax.backend import WIDE_VECTORS, prefer_wide_vectors


def test_prefer_wide_vectors_before_the_backend_starts():
    script = (
        "import os, jax, jax.numpy as jnp\n"
        "from ltsf_jax.backend import prefer_wide_vectors\n"
        "first = prefer_wide_vectors()\n"
        "flags = os.environ['XLA_FLAGS']\n"
        "jnp.ones(2).block_until_ready()\n"  # the backend starts with the flag (an unknown flag would abort here)
        "print(first, prefer_wide_vectors(), flags)\n"
    )
    env = {k: v for k, v in os.environ.items() if k != "XLA_FLAGS"} | {"JAX_PLATFORMS": "cpu"}
    out = subprocess.run([sys.executable, "-c", script], env=env, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.split() == ["True", "False", WIDE_VECTORS]  # set once; the second call sees it


def test_prefer_wide_vectors_after_the_backend_started(monkeypatch):
    jnp.ones(1).block_until_ready()
    monkeypatch.delenv("XLA_FLAGS", raising=False)
    with pytest.warns(UserWarning, match="before the first computation"):
        assert prefer_wide_vectors() is False
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert prefer_wide_vectors(warn=False) is False
    assert "XLA_FLAGS" not in os.environ
