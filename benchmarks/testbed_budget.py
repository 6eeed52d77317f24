"""Deviation budget of the virtual ground experiment (docs/model.md §8).

Prints, for the paper's rig (m_g = 9.5 kg, Omega_g = 0.05 rad/s, L_g0 = 0.45 m, 150 s
runs) and situation 1 at omega0 = -1.2, -1.6, -2.0 Omega:
the group mismatch, the motion class of the orbit and of the experiment, and the
deviation from the ideal continuous-thrust run of each effect alone (RK4 integration,
sampling + latency, camera noise, PWPF valves, mass loss) and of all together.
``--smoke`` runs one initial condition; ``--tune`` also tunes the PWPF by gradient.

    python benchmarks/testbed_budget.py [--smoke] [--tune]
"""

import argparse
import time

import jax

jax.config.update("jax_enable_x64", True)

import ltsf_jax as lj  # noqa: E402
from ltsf_jax.control.pwpf import PWPF, static_characteristics, measure_characteristics  # noqa: E402
from ltsf_jax.testbed.similarity import PAPER_TESTBED, geometric_axial_stiffness_N, p10_stiffness_factor, testbed_for  # noqa: E402
from ltsf_jax.testbed import Testbed, classify_trajectory, deviation_budget, pwpf_tracking_error, run_experiment, tune_pwpf  # noqa: E402


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--smoke", action="store_true")
    ap.add_argument("--tune", action="store_true")
    args = ap.parse_args()
    params = lj.FormationParams()
    tb = testbed_for(params, **PAPER_TESTBED)
    geo = testbed_for(params, **PAPER_TESTBED, axial_stiffness_N=geometric_axial_stiffness_N(params, rest_length_m=0.45))
    print(f"derived testbed: EA_g = {tb.axial_stiffness_N:.4f} N, mu_g = {tb.mu_m3_s2:.5g} m^3/s^2, r_Og = {tb.orbit_radius_m:.2f} m")
    print(f"geometric tether (90 N) group mismatch: {geo.mismatch()}")
    print(f"P10 stiffness factor (Omega/Omega_g)^2 = {p10_stiffness_factor(params, orbit_rate_rad_s=0.05):.4g}")
    rig = Testbed(tb)
    r = [0.05, 0.2, 0.5, 0.8]
    cf = static_characteristics(rig.pwpf, r)
    m = measure_characteristics(rig.pwpf, r, dt_s=1e-4, duration_s=20.0)
    print("PWPF (rig default) duty closed form / measured:", [f"{a:.4f}/{b:.4f}" for a, b in zip(cf.duty_cycle, m.duty_cycle)])
    orbits = rig.gas_duration_s / tb.orbital_period_s
    for w in ([-2.0] if args.smoke else [-1.2, -1.6, -2.0]):
        t0 = time.perf_counter()
        orbital, _ = classify_trajectory(lj.simulate(params, 1, 0.0, w, orbits=orbits))
        rec = run_experiment(rig, 1, 0.0, w)
        budget = deviation_budget(rig, 1, 0.0, w)
        print(f"\nomega0 = {w} Omega: orbit {orbital}, experiment {rec.motion_class} (in view {rec.in_view}, "
              f"peak command {rec.peak_command_ratio:.2f} F_on)  [{time.perf_counter() - t0:.1f} s]")
        for name, d in budget.items():
            print(f"  {name:12s} max |dr|/L_g0 = {d['max_position']:.3e}   final angle = {d['final_angle_rad']:.3e} rad")
    if args.tune:
        coarse = Testbed(tb, pwpf=PWPF(4.5, 0.15, 0.45, 0.15, min_pulse_s=0.01))
        tuned, hist = tune_pwpf(coarse, 1, 0.0, -1.2, duration_s=30.0)
        for label, p in (("textbook", coarse.pwpf), ("tuned", tuned)):
            e30 = float(pwpf_tracking_error(coarse, p, 1, 0.0, -1.2, duration_s=30.0))
            e150 = float(pwpf_tracking_error(coarse, p, 1, 0.0, -1.2, duration_s=150.0))
            print(f"{label:9s} K={float(p.gain):.3g} tau={float(p.time_constant_s):.3g} s U_on={float(p.u_on):.3g} "
                  f"U_off={float(p.u_off):.3g}: error 30 s {e30:.3e}, 150 s {e150:.3e}")


if __name__ == "__main__":
    main()
