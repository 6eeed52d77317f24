"""The exploration tools on a real map, timed: an animation of 10 orbits (GIF and MP4), the
explorer after two clicks, the shareable page and a headless-Chromium session on it (load,
hover, tap); everything it writes goes into a temporary folder, whose path it prints.

    python benchmarks/exploration_figures.py                            # the table
    python benchmarks/exploration_figures.py --figures docs/figures     # also the page's screenshot, domain_page.png

Prints one table: each step's wall time (s) and the size of what it wrote.
"""

from __future__ import annotations

import argparse
import shutil
import sys
import tempfile
import time
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

import matplotlib  # noqa: E402

matplotlib.use("Agg")

import numpy as np  # noqa: E402
from matplotlib.backend_bases import MouseEvent  # noqa: E402

import ltsf_jax as lj  # noqa: E402
from ltsf_jax import plotting  # noqa: E402
from ltsf_jax.interface.page import FIND_VIEW_JS, PIXEL_JS  # noqa: E402



def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--figures", type=Path, default=None, help="copy the page's screenshot (domain_page.png) here")
    parser.add_argument("--theta0", type=int, default=25, help="theta0 values of the map (default 25)")
    parser.add_argument("--omega", type=int, default=49, help="omega0/Omega values of the map (default 49)")
    args = parser.parse_args(argv)
    out = Path(tempfile.mkdtemp(prefix="ltsf-exploration-"))
    rows = []

    def step(name, fn, path=None):
        t = time.perf_counter()
        value = fn()
        rows.append((name, time.perf_counter() - t, f"{path.stat().st_size / 1e6:.2f} MB" if path else ""))
        return value

    params = lj.FormationParams()
    theta0, omega = np.linspace(-1.5, 1.5, args.theta0), np.linspace(-6.0, 6.0, args.omega)
    ds = step(f"map {args.theta0} x {args.omega}, 10 orbits", lambda: lj.sweep(params, 1, theta0, omega, progress=False))
    traj = step("simulate 10 orbits (compiles)", lambda: lj.simulate(params, 1, 0.3, -2.0, orbits=10))
    movie = step("animate: 201 frames", lambda: plotting.animate(traj, title="situation 1: theta0 = 0.3, omega0/Omega = -2"))
    step("  to GIF", lambda: movie.save(out / "animation.gif"), out / "animation.gif")
    step("  to MP4", lambda: movie.save(out / "animation.mp4"), out / "animation.mp4")

    ex = lj.explore(ds)
    ex.figure.canvas.draw()
    for th, om in ((0.0, -1.0), (0.4, 2.0)):
        x, y = ex.map_ax.transData.transform((om, th))
        event = MouseEvent("button_press_event", ex.figure.canvas, x, y, button=1)
        step(f"explorer click ({th:g}, {om:g})", lambda e=event: ex.figure.canvas.callbacks.process("button_press_event", e))
    step("  explorer figure", lambda: ex.figure.savefig(out / "explorer.png", dpi=90), out / "explorer.png")

    page = out / "domain_page.html"
    step("page (1 example per class)", lambda: plotting.to_html(ds, page), page)
    browser = shutil.which("chromium") or shutil.which("chromium-browser")
    if browser is None:
        print("no chromium: the browser steps are left out", file=sys.stderr)
    else:
        from playwright.sync_api import sync_playwright  # the extra 'test' has it

        with sync_playwright() as p:
            b = p.chromium.launch(executable_path=browser, args=["--no-sandbox"])
            tab = b.new_page(viewport={"width": 1120, "height": 800})
            step("  browser: load and render", lambda: (tab.goto(page.as_uri()), tab.wait_for_function(
                "() => window.Bokeh && Bokeh.index.roots.length > 0 && (" + FIND_VIEW_JS + ")('map')")))
            label = tab.evaluate("() => Bokeh.documents[0].get_model_by_name('examples').data_source.data")
            step("  browser: hover a cell", lambda: (tab.mouse.move(*tab.evaluate(PIXEL_JS, ["map", -3.0, 0.6])),
                                                       tab.locator("div.bk-tooltip-content").first.wait_for()))
            target = [label["omega_ratio"][-1], label["theta0"][-1], label["label"][-1]]
            step("  browser: tap a ringed cell", lambda: (tab.mouse.click(*tab.evaluate(PIXEL_JS, ["map", target[0], target[1]])),
                                                            tab.wait_for_function("(l) => Bokeh.documents[0].get_model_by_name('about').text.includes(l)", arg=target[2])))
            tab.mouse.move(*tab.evaluate(PIXEL_JS, ["map", -3.0, 0.6]))
            tab.locator("div.bk-tooltip-content").first.wait_for()
            step("  screenshot", lambda: tab.screenshot(path=str(out / "domain_page.png")), out / "domain_page.png")
            b.close()
            if args.figures:
                shutil.copy(out / "domain_page.png", args.figures / "domain_page.png")

    print(f"Exploration tools, situation 1, paper defaults ({time.strftime('%Y-%m-%d')}, {jax.device_count()} "
          f"{jax.devices()[0].platform} device, `python benchmarks/exploration_figures.py`); files in {out}\n")
    print("| step | s | wrote |\n|---|---|---|")
    for name, seconds, size in rows:
        print(f"| {name} | {seconds:.2f} | {size} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
