"""Cluster scaling: sweep throughput with 1 vs 2 Ray workers (and 1 vs 2 JAX devices).

Runs one domain-map sweep (situation 1, paper parameters, ``--theta`` x ``--omega`` grid,
``--orbits`` orbits, ``--chunk-size`` lanes per chunk) into a fresh store per
configuration, with `ltsf_jax.sweep_to_store`:

- ``serial``: this process, 1 device;
- ``devices=2``: a child process with ``XLA_FLAGS=--xla_force_host_platform_device_count=2``
  (the chunk sharded over 2 host devices);
- ``ray w=1`` and ``ray w=2``: a local Ray cluster started with ``w`` CPUs and ``w``
  actors.

Reported per configuration: ``startup`` (cluster start, worker start, compile; s),
``compute`` (the chunk loop; s), the compute-phase throughput in runs (initial
conditions) per second, and the speed-up over 1 worker. Every store is compared cell for
cell with the serial one. On the 2-core development machine two workers can at best
double the compute throughput; startup does not shrink (each worker compiles once).

Usage::

    python benchmarks/cluster_scaling.py                 # 8 x 24 grid, 1 orbit: ~1-2 min
    python benchmarks/cluster_scaling.py --theta 16 --omega 32 --orbits 2
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile

import jax

jax.config.update("jax_enable_x64", True)

import numpy as np  # noqa: E402
import xarray as xr  # noqa: E402

import ltsf_jax as lj  # noqa: E402
from ltsf_jax.storage.executors import sweep_to_store  # noqa: E402
from ltsf_jax.storage.store import open_store  # noqa: E402


def _grid(args):
    return np.linspace(-1.4, 1.4, args.theta), np.linspace(-5.0, 5.0, args.omega)


def _run(args, store, **kw):
    th, om = _grid(args)
    _, rep = sweep_to_store(lj.FormationParams(), 1, th, om, store, orbits=args.orbits, chunk_size=args.chunk_size, progress=False, **kw)
    return rep


def _child(args):
    rep = _run(args, args.child)
    print(json.dumps(dict(startup_s=rep.startup_s, compute_s=rep.compute_s, runs_per_s=rep.runs_per_s, devices=rep.devices)))


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--theta", type=int, default=8)
    ap.add_argument("--omega", type=int, default=24)
    ap.add_argument("--orbits", type=float, default=1.0)
    ap.add_argument("--chunk-size", type=int, default=8)
    ap.add_argument("--no-devices", action="store_true", help="skip the 2-device child process")
    ap.add_argument("--child", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        return _child(args)
    load0 = os.getloadavg()[0]
    tmp = tempfile.mkdtemp(prefix="ltsf_scaling_")
    rows = {}
    try:
        rep = _run(args, os.path.join(tmp, "serial.zarr"))
        rows["serial (1 device)"] = dict(startup_s=rep.startup_s, compute_s=rep.compute_s, runs_per_s=rep.runs_per_s)
        ref = open_store(os.path.join(tmp, "serial.zarr")).load()
        identical = {}
        if not args.no_devices:
            env = os.environ | {"XLA_FLAGS": "--xla_force_host_platform_device_count=2"}
            cmd = [sys.executable, __file__, "--theta", str(args.theta), "--omega", str(args.omega), "--orbits", str(args.orbits),
                   "--chunk-size", str(args.chunk_size), "--child", os.path.join(tmp, "dev2.zarr")]
            out = subprocess.run(cmd, env=env, capture_output=True, text=True, check=True)
            rows["serial (2 devices)"] = json.loads(out.stdout.strip().splitlines()[-1])
            identical["serial (2 devices)"] = open_store(os.path.join(tmp, "dev2.zarr")).load().identical(ref)
        for w in (1, 2):
            name = f"ray ({w} worker{'s' if w > 1 else ''})"
            rep = _run(args, os.path.join(tmp, f"ray{w}.zarr"), executor="ray", workers=w)
            rows[name] = dict(startup_s=rep.startup_s, compute_s=rep.compute_s, runs_per_s=rep.runs_per_s)
            identical[name] = open_store(os.path.join(tmp, f"ray{w}.zarr")).load().identical(ref)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    n = args.theta * args.omega
    print(f"situation 1, {n} runs of {args.orbits:g} orbits, {args.chunk_size} lanes per chunk, {os.cpu_count()} CPU cores, "
          f"load average {load0:.1f} before / {os.getloadavg()[0]:.1f} after (other processes share the cores)")
    print(f"{'configuration':<22} {'startup s':>10} {'compute s':>10} {'runs/s':>9} {'speed-up':>9}  identical to serial")
    base = rows["ray (1 worker)"]["runs_per_s"]
    for name, r in rows.items():
        same = "-" if name == "serial (1 device)" else str(identical.get(name))
        print(f"{name:<22} {r['startup_s']:10.1f} {r['compute_s']:10.2f} {r['runs_per_s']:9.1f} {r['runs_per_s'] / base:9.2f}  {same}")
    print("speed-up: compute-phase throughput over 1 Ray worker")


if __name__ == "__main__":
    main()
