"""Bad input at the command line: one line on stderr that names the flag and its allowed
range, exit status 2, no traceback, and, where no computation is needed, no JAX.

The table runs each case through `ltsf_jax.interface.cli.main` in this process (fast);
a few run end to end in a fresh process, timed. `benchmarks/bad_inputs.py` tabulates the
same kind of cases with their seconds.
"""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from ltsf_jax.interface import cli

ROOT = Path(__file__).resolve().parents[1]
ENV = os.environ | {"PYTHONPATH": str(ROOT), "JAX_PLATFORMS": "cpu"}

# (arguments, what the one line must say); none of them needs JAX to be refused
BEFORE_JAX = [
    (["domain", "--omega", "9**9**9:1:3"], "START must be a number (0.5, -1e-3) or a multiple of pi"),
    (["domain", "--theta0", "__import__('os').getpid():1:3"], "START must be a number"),
    (["domain", "--omega=-inf:1:3"], "START must be finite"),
    (["domain", "--omega", "0:nan:3"], "STOP must be finite"),
    (["domain", "--omega", "1:2"], "expected START:STOP:N"),
    (["domain", "--omega", "0:1:0"], "N must be an integer in [1, 1000000]"),
    (["domain", "--omega", "0:1:2.5"], "N must be an integer in [1, 1000000]"),
    (["domain", "--omega", "0:1:10000000"], "N must be an integer in [1, 1000000]"),
    (["domain", "--theta0=-2:2:5"], "theta0 must lie in the open interval (-pi/2, pi/2)"),
    (["domain", "--omega=-2000:6:3"], "omega_ratio must be in [-1000, 1000]"),
    (["domain", "--theta0=-1:1:100000", "--omega=-6:6:100000"], "a grid of 100000 x 100000 is 1e+10 runs"),
    (["simulate", "--mass-kg", "1e-300"], "oscillate at sqrt(EA/(m Omega^2 L)) = 1.3e+154 Omega"),
    (["simulate", "--mass-kg", "-1"], "mass_kg must be finite and > 0"),
    (["simulate", "--mass-kg", "1,2"], "mass_kg must be one number or 3 numbers"),
    (["simulate", "--mass-kg", "2**10"], "mass_kg must be a number"),
    (["simulate", "--rest-length-m", "0"], "rest_length_m must be finite and > 0"),
    (["simulate", "--rest-length-m", "1e9"], "rest_length_m = 1e+09 m is 144 of the orbit's radius"),
    (["simulate", "--axial-stiffness-N", "1e30"], "allowed up to 100000 Omega"),
    (["simulate", "--orbit-rate-rad-s", "10"], "inside the Earth (radius 6378 km)"),
    (["simulate", "--orbit-rate-rad-s", "1.25e-3"], "orbit_rate_rad_s <= 0.001211 rad/s"),
    (["simulate", "--eccentricity", "0.1"], "perigee 6254 km from the Earth's centre, inside the Earth"),
    (["simulate", "--orbit-rate-rad-s", "1e-12"], "oscillate at sqrt(EA/(m Omega^2 L)) = 1e+11 Omega"),
    (["simulate", "--eccentricity", "0.95"], "eccentricity must be in [0, 0.9)"),
    (["simulate", "--theta0", "nan"], "theta0 must be finite"),
    (["simulate", "--omega", "1e308"], "omega_ratio must be in [-1000, 1000]"),
    (["simulate", "--orbits", "0"], "orbits must be finite and > 0"),
    (["domain", "--orbits", "1e-9"], "orbits must be in [0.01, 10000]"),
    (["simulate", "--orbits", "1e7"], "orbits must be in [0.01, 10000]"),
    (["simulate", "--rtol", "10"], "rtol must be in [1e-14, 0.001]"),
    (["domain", "--rtol", "0.5"], "rtol must be in [1e-14, 0.001]"),
    (["domain", "--rtol", "1e-300"], "rtol must be in [1e-14, 0.001]"),
    (["domain", "--atol", "1"], "atol must be in (0, 0.001]"),
    (["domain", "--solver", "rk4"], "invalid choice: 'rk4'"),
    (["domain", "--steps-per-orbit", "1.5"], "steps_per_orbit must be an integer >= 1"),
    (["domain", "--mother", "wrong"], "invalid choice: 'wrong'"),
    (["domain", "--threshold", "1.5"], "collapse_threshold must be in (0, 1]"),
    (["domain", "--chunk-size", "0"], "chunk_size must be an integer >= 1"),
    (["table", "--tol", "0"], "tol must be finite and > 0"),
    (["table", "--theta0", "pi/2"], "theta0 must lie in the open interval (-pi/2, pi/2)"),
    (["domain", "--out", "/proc/x.zarr"], "the folder /proc does not take new files"),
    (["domain", "--out", "/nonexistent/x.zarr"], "the folder /nonexistent does not exist"),
    (["domain", "--plot", "/tmp/map.bmp"], "unknown figure format '.bmp'"),
    (["domain", "--html", "/proc/map.html"], "--html /proc/map.html: the folder /proc does not take new files"),
    (["domain", "--html", "/tmp/map.png"], "unknown page format '.png'; use one of .html, .htm"),
    (["simulate", "--animate", "/tmp/run.avi"], "unknown animation format '.avi'; use one of .gif, .mp4"),
    (["simulate", "--animate", "/nonexistent/run.gif"], "the folder /nonexistent does not exist"),
    (["simulate", "--fps", "0.5"], "fps must be an integer >= 1"),
    (["simulate", "--beads", "1.5"], "beads must be an integer >= 0"),
    (["simulate", "--tether-mass-kg", "-5"], "tether_mass_kg must be finite and >= 0"),
    (["domain", "--executor", "ray"], "--executor ray and --address need --store"),
    (["simulate", "--dtype", "float32"], "unrecognized arguments: --dtype float32"),
]


@pytest.mark.parametrize("argv, match", BEFORE_JAX, ids=[" ".join(a) for a, _ in BEFORE_JAX])
def test_a_bad_flag_is_one_line_naming_it(argv, match, capsys):
    try:
        status = cli.main(argv)
    except SystemExit as exit_:  # argparse's own refusals
        status = exit_.code
    err = capsys.readouterr().err
    assert status == 2 and match in err, err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err, err


def test_the_same_refusals_come_before_jax_loads():
    """Each of the table's refusals in a fresh process without importing JAX, each within
    moments (an expression such as ``9**9**9`` is parsed, never evaluated)."""
    script = textwrap.dedent(f"""
        import sys, time
        from ltsf_jax.interface import cli
        for argv in {[a for a, _ in BEFORE_JAX]!r}:
            t = time.perf_counter()
            try:
                status = cli.main(argv)
            except SystemExit as exit_:
                status = exit_.code
            assert status == 2 and time.perf_counter() - t < 1.0, (argv, status)
        print("jax" in sys.modules)
    """)
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, env=ENV, timeout=120)
    assert out.returncode == 0, out.stderr[-3000:]
    assert out.stdout.strip().splitlines()[-1] == "False"


def test_a_store_of_other_settings_and_a_dead_ray_address_are_refused_before_jax(tmp_path):
    """A store written with other settings is refused from its metadata, and a Ray address
    that no server answers from a connection attempt, both before JAX loads."""
    store = tmp_path / "s.zarr"
    tiny = ["--theta0=-0.5:0.5:2", "--omega=-1:1:2", "--orbits", "0.02", "--quiet"]
    assert cli.main(["domain", *tiny, "--store", str(store)]) == 0
    script = textwrap.dedent(f"""
        import sys
        from ltsf_jax.interface import cli
        tiny = {tiny!r}
        assert cli.main(["domain", *tiny[:2], "--orbits", "0.03", "--quiet", "--store", {str(store)!r}]) == 2
        assert cli.main(["domain", *tiny, "--store", {str(tmp_path / "r.zarr")!r}, "--executor", "ray",
                         "--address", "127.0.0.1:1"]) == 2
        print("jax" in sys.modules)
    """)
    t = time.perf_counter()
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, env=ENV, timeout=120)
    assert out.returncode == 0, out.stderr[-3000:]
    assert out.stdout.strip().splitlines()[-1] == "False" and time.perf_counter() - t < 10.0
    lines = out.stderr.strip().splitlines()
    assert "--orbits 0.02 (this run: 0.03)" in lines[0] and "no Ray cluster answers there" in lines[1], lines


def test_refusals_after_jax_are_one_line_too(capsys):
    """What needs the library's resolution (a float32 tolerance, the splitting's orbit) is
    refused in one line as well."""
    tiny = ["--theta0=-0.5:0.5:2", "--omega=-1:1:2", "--orbits", "0.02", "--quiet"]
    for argv, match in [(["domain", *tiny, "--dtype", "float32", "--rtol", "1e-8"], "rtol must be >= 1e-06"),
                        (["domain", *tiny, "--eccentricity", "0.05", "--solver", "blanes_moan4"],
                         "needs a circular orbit")]:
        assert cli.main(argv) == 2
        err = capsys.readouterr().err
        assert match in err and len(err.strip().splitlines()) == 1, err
