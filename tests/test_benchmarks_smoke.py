"""The benchmark scripts run (smallest configuration), and the numba baseline is the same algorithm.

The default set keeps the comparison of the numba baseline with the project's loop and
the paired A/B script; the other scripts' smoke runs (a minute or so of compiles each on
2 cores) are ``slow``.

``benchmarks/`` is not a package; its scripts are run as subprocesses and ``_baselines``
is imported from its directory. numba is an optional dependency (``pip install .[bench]``).
"""

import math
import os
import subprocess
import sys

import numpy as np
import pytest

import ltsf_jax as lj

pytest.importorskip("numba")
pytest.importorskip("scipy")

BENCH = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "benchmarks")


def _run_smoke(script, *extra):
    p = subprocess.run([sys.executable, os.path.join(BENCH, script), "--smoke", *extra], capture_output=True, text=True,
                       timeout=600)
    assert p.returncode == 0, p.stderr[-3000:]
    return p.stdout


@pytest.mark.slow  # a minute or more of compiles on 2 cores
def test_sweep_throughput_smoke():
    out = _run_smoke("sweep_throughput.py")
    assert "| N | method | ms / traj-orbit (wall)" in out
    for label in ("project run_points", "project, XLA's default CPU options", "project run_points, blanes_moan4 (1024 steps / orbit)",
                  "project run_points, float32", "project run_points, blanes_moan4, float32",
                  "(a) vmap diffeqsolve", "(b) numba Tsit5", "(b') numba Tsit5, SIMD across lanes", "(c) scipy RK45"):
        assert f"| 16 | {label}" in out, out
    assert "float32 over float64, splitting |" in out
    assert "| N | vs (a) vmap diffeqsolve |" in out
    assert ("failed lanes: project 0, project-xla-default 0, project-splitting 0, project-float32 0, project-splitting-float32 0, "
            "diffrax 0, numba 0, numba-lanes 0") in out


@pytest.mark.slow  # six short lines, each compiled in both dtypes
def test_float32_scripts_run(tmp_path):
    """The float32 critical-value check and the class-agreement script with its reference cache."""
    p = subprocess.run([sys.executable, os.path.join(BENCH, "float32_critical.py"), "--orbits", "0.2", "--max", "0.2",
                        "--solvers", "blanes_moan4"], capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr[-3000:]
    assert p.stdout.count("| blanes_moan4 |") == 3 and "all first values identical:" in p.stdout
    cache = str(tmp_path / "ref.zarr")
    for _ in range(2):
        p = subprocess.run([sys.executable, os.path.join(BENCH, "class_agreement.py"), "--n", "4", "--orbits", "0.2", "--dtype",
                            "float32", "--reference-cache", cache], capture_output=True, text=True, timeout=600)
        assert p.returncode == 0, p.stderr[-3000:]
        assert "tsit5, float32, rtol 1e-06" in p.stdout and "classes agree on" in p.stdout
    assert f"(read from {cache})" in p.stdout


@pytest.mark.slow  # compiles of both solvers
def test_device_throughput_smoke(tmp_path):
    out = _run_smoke("device_throughput.py", "--json", str(tmp_path / "t.json"))
    rows = [ln for ln in out.splitlines() if ln.startswith("| 64 |")]
    assert [(r.split("|")[2].strip(), r.split("|")[3].strip()) for r in rows] == [
        ("tsit5", "float64"), ("tsit5", "float32"), ("blanes_moan4", "float64"), ("blanes_moan4", "float32")], out
    assert all(r.split("|")[7].strip() == "0" for r in rows), out  # no failed run
    assert (tmp_path / "t.json").stat().st_size > 100


@pytest.mark.slow  # a minute or more of compiles on 2 cores
def test_eccentric_study_smoke(tmp_path):
    out = _run_smoke("eccentric_study.py", "--plot", str(tmp_path / "maps.png"))
    rows = [ln for ln in out.splitlines() if ln.startswith("| 0")]
    assert len(rows) == 3, out  # e = 0, and e = 0.05 from perigee and from apogee
    for row in rows:
        cells = [c.strip() for c in row.strip("|").split("|")]
        assert sum(float(c.rstrip(" %")) for c in cells[2:6]) == pytest.approx(100.0, abs=0.2), row
        assert cells[8].startswith("yes, yes"), row  # the forced libration: converged, taut
    assert (tmp_path / "maps.png").stat().st_size > 10_000


@pytest.mark.slow  # 20 s: four 0.3-orbit runs, J2 and drag on and off
def test_environment_study_smoke():
    out = _run_smoke("environment_study.py")
    rows = [ln for ln in out.splitlines() if ln.startswith("| 400 km")]
    assert [r.split("|")[2].strip() for r in rows] == ["Kepler", "J2", "drag", "J2 + drag"], out
    assert all(" failed" not in r for r in rows), out


@pytest.mark.slow  # a minute or more of compiles on 2 cores
def test_boundary_curves_smoke(tmp_path):
    """Situation 2 at 2 orbits: every curve continued from theta0 = 0 and on the class change of a sweep."""
    out = _run_smoke("boundary_curves.py", "--out", str(tmp_path / "curves.png"))
    rows = [ln for ln in out.splitlines() if ln.startswith("| 2 |")]
    assert len(rows) == 4, out
    for row in rows:
        cells = [c.strip() for c in row.strip("|").split("|")]
        converged, total = map(int, cells[3].split("/"))
        on_change, checked = map(int, cells[7].split("/"))
        assert converged >= 1 and on_change == checked == converged, row
    assert (tmp_path / "curves.png").stat().st_size > 10_000


@pytest.mark.slow  # a minute or more of compiles on 2 cores
def test_work_precision_smoke():
    out = _run_smoke("work_precision.py")
    assert "| method | setting | wall ms / orbit" in out
    for label in ("diffrax Tsit5", "diffrax Dopri8", "project tsit5", "project dopri8", "numba Tsit5", "scipy DOP853"):
        assert f"| {label} | rtol 1e-06 |" in out, out
    assert "| project blanes_moan4 | 512 steps / orbit |" in out, out


@pytest.mark.slow  # a minute or more of compiles on 2 cores
def test_map_work_precision_smoke():
    p = subprocess.run([sys.executable, os.path.join(BENCH, "map_work_precision.py"), "--n", "4", "--orbits", "0.05",
                        "--rtols", "1e-6", "--steps", "512"], capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr[-3000:]
    assert "| tsit5 rtol 1e-06 |" in p.stdout and "| blanes_moan4 512 / orbit |" in p.stdout, p.stdout


@pytest.mark.slow  # 9 s: two exported packages; the other benchmark smokes run in the default set
def test_loop_ab_smoke():
    """Two copies of one revision, imported side by side in one process, give the same results."""
    if subprocess.run(["git", "-C", BENCH, "rev-parse", "HEAD"], capture_output=True).returncode != 0:
        pytest.skip("not a git checkout")
    out = _run_smoke("loop_ab.py", "--base", "HEAD", "--head", "HEAD")
    assert "| A: HEAD |" in out and "| B: HEAD |" in out, out
    assert "speedup of B over A, paired per round: median" in out
    assert "results: bit for bit the same" in out, out


def test_numba_baseline_matches_project_loop(params):
    """Same controller, tableau and diagnostics: numba Tsit5 equals the project's loop.

    Pre-stretched pendulum-like start (taut tethers, no switch of the tension law), one
    orbit, rtol 1e-8: both take the same accepted steps (allowed: 2 apart, from rounding
    near a rejection threshold). Measured: steps equal (1627, 1712), min distances 2e-13
    and 6e-13 L0 apart, total rotation 2e-15 rad, max |alpha| 3e-11 rad, Jacobi drift
    (itself 3e-11) 1.5e-14 apart. Tolerances: ~100x those.
    """
    sys.path.insert(0, BENCH)
    try:
        import _baselines as B
    finally:
        sys.path.remove(BENCH)
    for theta0, w in ((0.3, -0.5), (-0.8, 0.7)):
        d = lj.diagnose(params, 1, theta0, w, orbits=1.0, prestretch=True, rtol=1e-8, atol=1e-9)
        assert int(d.status) == 0
        nb = B.numba_tsit5(B.initial_states([theta0], [w], prestretch=True), 1.0, 1e-8, 1e-9)
        assert int(nb["status"][0]) == 0
        assert abs(int(nb["num_steps"][0]) - int(d.num_steps)) <= 2
        assert abs(int(nb["num_tries"][0] - nb["num_steps"][0]) - int(d.num_rejected_steps)) <= 2
        assert float(d.min_distance_01) > 1.0  # taut throughout
        np.testing.assert_allclose(nb["min_distance_01"][0], float(d.min_distance_01), rtol=0, atol=1e-10)
        np.testing.assert_allclose(nb["min_distance_02"][0], float(d.min_distance_02), rtol=0, atol=1e-10)
        np.testing.assert_allclose(nb["total_rotation"][0], float(d.total_rotation), rtol=0, atol=1e-10)
        np.testing.assert_allclose(nb["max_abs_angle"][0], float(d.max_abs_angle), rtol=0, atol=1e-9)
        np.testing.assert_allclose(nb["jacobi_drift"][0], float(d.jacobi_drift), rtol=0, atol=1e-12)
        assert int(nb["spin_sign_changes"][0]) == int(d.spin_sign_changes)
        # and the final angle is the one the numba state gives
        alpha_T = float(B.final_angle(nb["y1"][0]))
        assert float(B.angle_error(alpha_T, theta0 + float(d.total_rotation))) < 1e-10
        assert math.isfinite(alpha_T)


@pytest.mark.slow  # a minute or more of compiles on 2 cores
def test_numba_lanes_is_numba_tsit5():
    """Baseline (b') takes (b)'s steps: the same arithmetic, 16 runs per SIMD block.

    40 domain-map starts (slack bounces, spins, |omega0/Omega| up to 6), 0.3 orbit, more
    runs than lanes (lanes refill from the queue), and a step budget that stops some
    runs: every diagnostic, status and final state equal. Measured: bit for bit equal
    (2048 runs of one orbit, too); the tolerance only allows for a compiler that
    contracts to fused multiply-adds.
    """
    sys.path.insert(0, BENCH)
    try:
        import _baselines as B
    finally:
        sys.path.remove(BENCH)
    y0 = B.initial_states(*B.sample_points(40))
    for max_steps in (None, 900):
        a = B.numba_lanes(y0, 0.3, 1e-8, 1e-9, max_steps=max_steps)
        b = B.numba_tsit5(y0, 0.3, 1e-8, 1e-9, max_steps=max_steps)
        for name in ("num_steps", "num_tries", "status", "spin_sign_changes"):
            np.testing.assert_array_equal(a[name], b[name], err_msg=name)
        for name in ("min_distance_01", "min_distance_02", "max_abs_angle", "total_rotation", "slack_fraction",
                     "jacobi_drift", "y1"):
            np.testing.assert_allclose(a[name], b[name], rtol=1e-9, atol=1e-12, err_msg=name)
    assert np.any(b["status"] == 1) and np.any(b["status"] == 0)  # the budget stopped some runs, not all
    with pytest.raises(ValueError, match="in-plane"):
        B.numba_lanes(y0 + 1e-3, 0.1, 1e-8, 1e-9)


@pytest.mark.slow  # a minute or more of compiles on 2 cores
def test_xla_cpu_ceiling_smoke():
    """The synthetic kernel chain's table and the loops' kernel census come out, and XLA
    counts the chain's flops as written (the kernel counts themselves are XLA's business,
    not asserted)."""
    out = _run_smoke("xla_cpu_ceiling.py")
    rows = [[c.strip() for c in ln.strip("|").split("|")] for ln in out.splitlines() if ln.startswith("| 256 |")]
    assert [r[2] for r in rows] == ["1", "4"], out
    assert int(rows[1][3]) < int(rows[0][3]), out  # fusing 4 arrays per kernel leaves fewer kernels
    assert all(r[4] == "1.00" for r in rows), out
    cells = ([c.strip() for c in ln.strip("|").split("|")] for ln in out.splitlines())
    loops = {r[0]: r for r in cells if r[0] in ("tsit5", "blanes_moan4")}
    assert set(loops) == {"tsit5", "blanes_moan4"}, out
    assert all(int(r[1]) > 0 and int(r[2]) >= int(r[1]) for r in loops.values()), out  # kernels found, each reads an array
    assert loops["blanes_moan4"][5].endswith("GB/s"), out


@pytest.mark.slow  # a minute or more of compiles on 2 cores
def test_kink_substeps_smoke():
    """The kink-aware splitting predicts switches on unstretched starts and beats the plain one at its own step count."""
    out = _run_smoke("kink_substeps.py")
    rows = {r[1]: r for r in ([c.strip() for c in ln.strip("|").split("|")] for ln in out.splitlines() if ln.startswith("| 0.02 |"))}
    assert len(rows) == 5, out
    median = lambda label: float(rows[label][3].split("/")[0])
    assert median("kink-aware, 256 steps / orbit") < median("plain, 256 steps / orbit"), out
    assert int(rows["kink-aware, 256 steps / orbit"][5]) >= 1 and int(rows["plain, 256 steps / orbit"][5]) == 0, out


@pytest.mark.slow  # compiles of three searches
def test_critical_scripts_run(tmp_path):
    """The gradient-vs-bisection benchmark and the README table script, at 1 orbit of
    situation 2; the table script rewrites only its marked block."""
    p = subprocess.run([sys.executable, os.path.join(BENCH, "critical_cost.py"), "--situation", "2", "--orbits", "1",
                        "--width", "1e-3", "--repeat", "1"], capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr[-3000:]
    assert "| class bisection |" in p.stdout and "speed-up of 'gradient, local check'" in p.stdout
    readme = tmp_path / "README.md"
    readme.write_text("before\n<!-- critical-table:start -->\nold\n<!-- critical-table:end -->\nafter\n")
    p = subprocess.run([sys.executable, os.path.join(BENCH, "critical_table.py"), "--situation", "2", "--orbits", "1",
                        "--tol", "0.01", "--readme", str(readme)], capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr[-3000:]
    text = readme.read_text()
    assert text.startswith("before\n") and text.endswith("after\n") and "\nold\n" not in text  # the block replaced
    assert text.count("| < 0 |") == 3 and text.count("| > 0 |") == 3


@pytest.mark.slow  # eight short critical-value searches and four small maps
def test_asymmetry_study_smoke(tmp_path):
    out = _run_smoke("asymmetry_study.py", "--plot", str(tmp_path / "maps.png"))
    assert "| m0/m1 | start | pendulum limit |" in out and "| L2/L1 | start | pendulum limit |" in out
    assert "| 1 | pre-stretched |" in out
    assert (tmp_path / "maps.png").stat().st_size > 10_000


@pytest.mark.slow  # two tiny maps and critical values with beads, compiled; a 2 x 2 map per bead count
def test_tether_mass_scripts_run(tmp_path):
    out = _run_smoke("tether_mass_study.py", "--out", str(tmp_path / "study"), "--plot", str(tmp_path / "maps.png"))
    assert "| 0.1 | 2 | blanes_moan4 (6144) |" in out and "| 0 | 0 | tsit5 (rtol 1e-08) |" in out
    assert out.count("| 0.1 | 2 |") == 2  # the map and the critical values
    assert (tmp_path / "maps.png").stat().st_size > 10_000
    p = subprocess.run([sys.executable, os.path.join(BENCH, "bead_cost.py"), "--map", "2", "--beads", "0,1", "--orbits", "0.05",
                        "--ratio", "0.1"], capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr[-3000:]
    assert "| 0 | 3 | tsit5 |" in p.stdout and "| 1 | 5 | blanes_moan4 |" in p.stdout


@pytest.mark.slow  # a small tilted map, a coarse curve of periodic orbits, the rigid line's bands
def test_out_of_plane_study_smoke(tmp_path):
    out = _run_smoke("out_of_plane_study.py", "--plot", str(tmp_path / "oop.png"))
    assert "| class | sign of omega0 | cells | tilt grew > 10x |" in out and "| spinning | < 0 |" in out
    rigid = [ln for ln in out.splitlines() if ln.startswith("| [") and ln.count("|") == 4]
    assert len(rigid) >= 2, out  # the libration's band, mirrored in the sign of omega0
    assert (tmp_path / "oop.png").stat().st_size > 10_000


@pytest.mark.slow  # small maps of three situations, with and without refinement and early exit
def test_adaptive_map_smoke():
    out = _run_smoke("adaptive_map.py")
    assert out.count("| 33 x 33 |") == 3, out
    assert "| situation | settings | cells | without s | with s |" in out and "| True |" in out and "| False |" not in out


@pytest.mark.slow  # one short reeled run, compiled
def test_deployment_baselines_smoke():
    out = _run_smoke("deployment_baselines.py")
    assert "| law | time (orbits) |" in out and "| bang-bang at 5 L0 Omega |" in out


@pytest.mark.slow  # one coarse search with a reel, compiled
def test_deployment_critical_smoke():
    out = _run_smoke("deployment_critical.py")
    assert "pendulum limit" in out and "deploy 0.9 -> 1 L0 in 0.2 orbit" in out


@pytest.mark.slow  # three steps of a small design, its gradient check and three programs' figures
def test_spin_up_design_smoke(tmp_path):
    out = _run_smoke("spin_up_design.py", "--plot", str(tmp_path / "spin_up.png"))
    assert "| designed (continuous) |" in out and "| constant full thrust |" in out
    assert "gradient against central differences" in out and (tmp_path / "spin_up.png").exists()


@pytest.mark.slow  # three steps of a small design, its gradient check and four programs' figures
def test_deployment_design_smoke(tmp_path):
    out = _run_smoke("deployment_design.py", "--plot", str(tmp_path / "deployment.png"))
    assert "| designed |" in out and "| Kissel's exponential law |" in out and "| bang-bang |" in out
    assert "gradient against central differences" in out and (tmp_path / "deployment.png").exists()
