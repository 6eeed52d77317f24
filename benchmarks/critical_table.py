"""The critical-value table of the README, regenerated: `ltsf table` as markdown, dated.

Runs the three columns of `ltsf table` (class boundary from the paper's start, gradient
search and class boundary from the pre-stretched start) for both signs of ``omega0`` and
prints a markdown table with the date, the command and the machine; numbers only where the
boundary is a clean single change, onset intervals where it is fragmented.
``--readme README.md`` replaces the block between the README's ``critical-table`` markers.

    python benchmarks/critical_table.py --situation 1 --readme README.md
    python benchmarks/critical_table.py --situation 2 --mother held
"""

from __future__ import annotations

import argparse
import datetime
import os
import platform
import re
import sys
import time

import jax

jax.config.update("jax_enable_x64", True)

import ltsf_jax as lj  # noqa: E402
from ltsf_jax.analyses.taut import critical_table, shown  # noqa: E402

START, END = "<!-- critical-table:start -->", "<!-- critical-table:end -->"


def markdown(args) -> str:
    t = time.perf_counter()
    options = lj.RunOptions(orbits=args.orbits, mother=args.mother)
    rows = critical_table(lj.FormationParams(), args.situation, options, tol=args.tol)
    total = time.perf_counter() - t
    command = "python benchmarks/critical_table.py " + " ".join(sys.argv[1:])
    cpu = platform.processor() or platform.machine()
    out = [f"Situation {args.situation}, paper defaults, `theta0 = 0`, {args.orbits:g} orbits, mother "
           f"{args.mother or 'default'}, bracket width {args.tol:g} (`{command}`, {datetime.date.today()}, "
           f"{os.cpu_count()} cores {cpu}, {total:.0f} s). A number where the class changes once; where the "
           "classes alternate (fragmented), the onset interval from the first value of the new class to the last "
           "of the old, with the new class's share. `*`: the gradient fell back to the class boundary.", "",
           "| `omega0` | start | method | pendulum limit | spinning onset | quantity | s |", "|---|---|---|---|---|---|---|"]
    for sign, start, method, r, seconds in rows:
        cells, quantities = [], set()
        for s in (r.pendulum, r.spinning):
            value, where = shown(s)
            star = "*" if method == "gradient" and s.method != "gradient" else ""
            cells.append((where if s.fragmented else f"{value} {where}") + star)
            quantities.add(s.quantity)
        out.append(f"| {'< 0' if sign < 0 else '> 0'} | {start} | {method} | {cells[0]} | {cells[1]} | "
                   f"{' / '.join(sorted(quantities))} | {seconds:.0f} |")
    if args.situation == 1:
        out += ["", "Published (omega0 < 0, the paper's start): pendulum-like below 1.33, spinning above 1.83."]
    return "\n".join(out)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--situation", type=int, choices=(1, 2, 3), default=1)
    ap.add_argument("--orbits", type=float, default=10.0)
    ap.add_argument("--mother", choices=("free", "held"), default=None)
    ap.add_argument("--tol", type=float, default=1e-3)
    ap.add_argument("--readme", help="replace the block between the critical-table markers of this file")
    args = ap.parse_args(argv)
    if args.readme and START not in open(args.readme).read():
        ap.error(f"{args.readme} has no {START} ... {END} block")
    table = markdown(args)
    print(table)
    if args.readme:
        text = open(args.readme).read()
        text = re.sub(re.escape(START) + ".*?" + re.escape(END), lambda _: f"{START}\n{table}\n{END}", text, flags=re.S)
        open(args.readme, "w").write(text)
        print(f"wrote {args.readme}")


if __name__ == "__main__":
    main()
