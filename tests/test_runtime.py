"""Entry-point settings (`ltsf_jax.runtime`): float64 and the XLA vector-width flag."""

import os
import subprocess
import sys


def _run(code: str, flags: str | None) -> str:
    env = {k: v for k, v in os.environ.items() if k != "XLA_FLAGS"}
    if flags is not None:
        env["XLA_FLAGS"] = flags
    return subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True).stdout


def test_configure_sets_x64_and_keeps_user_flags():
    code = ("import os, jax; from ltsf_jax.runtime import configure; configure(wide_vectors=True); "
            "import jax.numpy as jnp; print(jnp.ones(1).dtype, os.environ['XLA_FLAGS'])")
    assert _run(code, None).split() == ["float64", "--xla_cpu_prefer_vector_width=512"]
    # a user's own vector width wins; other flags are kept
    out = _run(code, "--xla_cpu_prefer_vector_width=256 --xla_backend_optimization_level=2").split()
    assert out == ["float64", "--xla_cpu_prefer_vector_width=256", "--xla_backend_optimization_level=2"]
    code_off = code.replace("wide_vectors=True", "wide_vectors=False")
    assert _run(code_off, "--xla_backend_optimization_level=2").split() == ["float64", "--xla_backend_optimization_level=2"]
