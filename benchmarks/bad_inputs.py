"""Bad inputs at the command line, each in a fresh process: exit status, seconds, first line.

Every case is an ``ltsf`` command a user might type by mistake (or in bad faith: an
expression for a number). A good answer is one line on stderr naming the flag and its
allowed range, exit status 2, no traceback, and quickly (before JAX loads where no
computation is needed). The table prints each case's exit status, wall seconds, whether a
traceback appeared, and the first line of stderr (or of stdout when stderr is empty).

    python benchmarks/bad_inputs.py [--repo DIR] [--timeout 60] [--only SUBSTRING]

``--repo``: the checkout whose ``ltsf_jax`` runs (default: this one), so two versions can be
tabulated by the same cases.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time

TINY = ["--theta0=-0.5:0.5:2", "--omega=-1:1:2", "--orbits", "0.05", "--quiet"]
CASES = [  # (label, arguments); "{tmp}" is a scratch folder, "{store}" a store of TINY's settings
    ("expression as a number", ["domain", "--omega", "9**9**9:1:3"]),
    ("code as a number", ["domain", "--theta0", "__import__('os').getpid():1:3"]),
    ("infinite range bound", ["domain", "--omega=-inf:1:3"]),
    ("NaN range bound", ["domain", "--omega", "nan:1:3"]),
    ("range without N", ["domain", "--omega", "1:2"]),
    ("range N = 0", ["domain", "--omega", "0:1:0"]),
    ("words in a range", ["domain", "--omega", "a:b:3"]),
    ("theta0 outside (-pi/2, pi/2)", ["domain", "--theta0=-2:2:5"]),
    ("pi forms (valid)", ["domain", "--theta0=-pi/4:pi/4:2", "--omega=-1:1:2", "--orbits", "0.05", "--quiet"]),
    ("huge grid", ["domain", "--theta0=-1:1:100000", "--omega=-6:6:100000"]),
    ("tiny mass", ["simulate", "--mass-kg", "1e-300", "--orbits", "1"]),
    ("negative mass", ["simulate", "--mass-kg", "-1"]),
    ("mass list of 2", ["simulate", "--mass-kg", "1,2"]),
    ("zero tether length", ["simulate", "--rest-length-m", "0"]),
    ("tether longer than the orbit", ["simulate", "--rest-length-m", "1e9"]),
    ("huge stiffness", ["simulate", "--axial-stiffness-N", "1e30"]),
    ("orbit inside the Earth", ["simulate", "--orbit-rate-rad-s", "10"]),
    ("perigee inside the Earth", ["simulate", "--eccentricity", "0.8"]),
    ("orbit rate 1e-12", ["simulate", "--orbit-rate-rad-s", "1e-12"]),
    ("eccentricity 0.95", ["simulate", "--eccentricity", "0.95"]),
    ("NaN theta0", ["simulate", "--theta0", "nan"]),
    ("huge spin rate", ["simulate", "--omega", "1e308"]),
    ("orbits 0", ["simulate", "--orbits", "0"]),
    ("orbits 1e-9", ["domain", *TINY[:2], "--orbits", "1e-9", "--quiet"]),
    ("orbits 1e7", ["simulate", "--orbits", "1e7"]),
    ("rtol 10", ["simulate", "--rtol", "10", "--orbits", "0.1"]),
    ("rtol 0.5", ["domain", *TINY, "--rtol", "0.5"]),
    ("rtol 1e-300", ["domain", *TINY, "--rtol", "1e-300", "--atol", "1e-300"]),
    ("float32 rtol 1e-8", ["domain", *TINY, "--dtype", "float32", "--rtol", "1e-8"]),
    ("splitting on an ellipse", ["domain", *TINY, "--eccentricity", "0.05", "--solver", "blanes_moan4"]),
    ("unknown solver", ["domain", "--solver", "rk4"]),
    ("fractional steps per orbit", ["domain", "--steps-per-orbit", "1.5"]),
    ("unknown mother", ["domain", "--mother", "wrong"]),
    ("threshold 1.5", ["domain", "--threshold", "1.5"]),
    ("chunk size 0", ["domain", "--chunk-size", "0"]),
    ("table tol 0", ["table", "--tol", "0"]),
    ("plot format .bmp", ["domain", "--plot", "{tmp}/map.bmp"]),
    ("page in /proc", ["domain", "--html", "/proc/map.html"]),
    ("page as .png", ["domain", "--html", "{tmp}/map.png"]),
    ("animation format .avi", ["simulate", "--animate", "{tmp}/run.avi"]),
    ("animation in a missing folder", ["simulate", "--animate", "/nonexistent/run.gif"]),
    ("fractional beads", ["simulate", "--beads", "1.5"]),
    ("negative tether mass", ["simulate", "--tether-mass-kg", "-5"]),
    ("beads without a tether mass", ["simulate", "--beads", "2", "--orbits", "0.01"]),
    ("out in /proc", ["domain", "--out", "/proc/x.zarr"]),
    ("out in a missing folder", ["domain", "--out", "/nonexistent/x.zarr"]),
    ("store of other settings", ["domain", *TINY[:2], "--orbits", "0.1", "--quiet", "--store", "{store}"]),
    ("Ray at a bad address", ["domain", *TINY, "--store", "{tmp}/ray.zarr", "--executor", "ray", "--address", "127.0.0.1:1"]),
    ("Ray without a store", ["domain", *TINY, "--executor", "ray"]),
    ("simulate --dtype", ["simulate", "--dtype", "float32"]),
    ("adaptive map too small to refine", ["domain", *TINY, "--adaptive"]),
    ("coarse stride not a power of two", ["domain", "--adaptive", "--coarse", "3"]),
    ("coarse without --adaptive", ["domain", "--coarse", "4"]),
    ("tilt in situation 2, ideal control", ["simulate", "--situation", "2", "--tilt0", "0.1"]),
]


def run(repo: str, args: list[str], timeout: float) -> tuple[str, float, bool, str]:
    """``(exit status, seconds, traceback?, first line)`` of ``ltsf args`` in a fresh process."""
    env = os.environ | {"JAX_PLATFORMS": "cpu", "PYTHONPATH": repo}
    t = time.perf_counter()
    try:
        p = subprocess.run([sys.executable, "-m", "ltsf_jax", *args], cwd=repo, env=env, capture_output=True, text=True,
                           timeout=timeout)
    except subprocess.TimeoutExpired:
        return "killed", time.perf_counter() - t, False, f"(no answer in {timeout:g} s)"
    seconds = time.perf_counter() - t
    lines = [ln for ln in (p.stderr or p.stdout).splitlines() if ln.strip()]
    first = lines[0] if lines else ""
    return str(p.returncode), seconds, "Traceback" in p.stderr, first


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repo", default=os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    ap.add_argument("--timeout", type=float, default=60.0)
    ap.add_argument("--only", default=None, help="run the cases whose label contains this")
    args = ap.parse_args(argv)
    repo = os.path.abspath(args.repo)
    with tempfile.TemporaryDirectory() as tmp:
        store = os.path.join(tmp, "store.zarr")
        subprocess.run([sys.executable, "-m", "ltsf_jax", "domain", *TINY, "--store", store], cwd=repo,
                       env=os.environ | {"JAX_PLATFORMS": "cpu", "PYTHONPATH": repo}, capture_output=True, timeout=600)
        print(f"# bad inputs — {time.strftime('%Y-%m-%d %H:%M')}, {repo}\n")
        print("| case | exit | s | traceback | first line |")
        print("|---|---|---|---|---|")
        for label, case in CASES:
            if args.only and args.only not in label:
                continue
            case = [a.replace("{tmp}", tmp).replace("{store}", store) for a in case]
            status, seconds, tb, first = run(repo, case, args.timeout)
            first = first.replace("|", "\\|")
            print(f"| {label} | {status} | {seconds:.1f} | {'yes' if tb else ''} | {first[:160]} |", flush=True)


if __name__ == "__main__":
    main()
