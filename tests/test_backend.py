"""`ltsf_jax.solvers.backend`: per-compile CPU options reach XLA and leave the sweep's results as they are."""

import os
import subprocess
import sys
import textwrap

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import ltsf_jax.solvers.backend as backend
from ltsf_jax import FormationParams, RunOptions
from ltsf_jax.solvers.batch import run_points
from ltsf_jax.solvers.record import resolve_loop


def test_options_reach_the_compiler_of_that_program_only(tmp_path):
    script = textwrap.dedent("""
        import jax, jax.numpy as jnp
        jax.config.update("jax_enable_x64", True)
        from ltsf_jax.solvers.backend import cpu_tuned_jit
        tuned = cpu_tuned_jit(lambda x, *, y: jnp.sin(x) * y)
        plain = jax.jit(lambda x: jnp.cos(x))
        print(float(tuned(jnp.ones(64), y=2.0)[0]), float(plain(jnp.ones(64))[0]))
    """)
    env = {k: v for k, v in os.environ.items() if k != "XLA_FLAGS"} | {
        "JAX_PLATFORMS": "cpu", "XLA_FLAGS": f"--xla_dump_to={tmp_path}"}
    out = subprocess.run([sys.executable, "-c", script], env=env, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr[-2000:]
    np.testing.assert_allclose([float(v) for v in out.stdout.split()], [np.sin(1.0) * 2.0, np.cos(1.0)], rtol=1e-14)
    width = {p.name: "xla_cpu_prefer_vector_width: 512" in p.read_text() for p in tmp_path.glob("*lambda*.debug_options")}
    assert sorted(width.values()) == [False, True], width  # the tuned program has it, the plain jit not


def test_platform_of_the_arguments():
    assert backend.platform_of(((jnp.ones(2),), {})) == jax.devices()[0].platform
    assert backend.platform_of(((1.0, "a"), {})) == jax.default_backend()  # no array: the default backend


@pytest.mark.slow  # 10 s: two compiles of the sweep; the options themselves are checked above
def test_sweep_results_bit_for_bit_with_xla_defaults(monkeypatch):
    """The documented claim of `CPU_COMPILER_OPTIONS`: wider vectors, same arithmetic."""
    th = np.linspace(-1.2, 1.2, 8)
    om = np.linspace(-4.0, 4.0, 8)
    record = resolve_loop(FormationParams(), 1, RunOptions(orbits=0.3))
    tuned = run_points(record, th, om, progress=False)
    monkeypatch.setattr(backend, "CPU_COMPILER_OPTIONS", {})
    default = run_points(record, th, om, progress=False)
    assert tuned.keys() == default.keys()
    for name in tuned:
        np.testing.assert_array_equal(tuned[name], default[name], err_msg=name)
