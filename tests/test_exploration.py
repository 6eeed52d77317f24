"""Exploring a map: the explorer's callbacks driven from Python as a click would drive them,
and the shareable page opened in a real browser (headless Chromium), hovered and tapped as
a person would, failing on any JavaScript error or network request."""

import os
import shutil
import time

import matplotlib

matplotlib.use("Agg")

import numpy as np  # noqa: E402
import pytest  # noqa: E402
from matplotlib.backend_bases import MouseEvent  # noqa: E402
from PIL import Image  # noqa: E402

import ltsf_jax as lj  # noqa: E402
from ltsf_jax import plotting  # noqa: E402
from ltsf_jax.interface.page import FIND_VIEW_JS, PIXEL_JS  # noqa: E402
from ltsf_jax.interface import cli  # noqa: E402

THETA0 = np.array([-0.6, 0.0, 0.6])
OMEGA = np.array([-4.0, -2.0, -1.0, 0.5, 1.5])


@pytest.fixture(scope="module")
def grid_map(params, tmp_path_factory):
    """A 3 x 5 store of half an orbit with a non-default setting (rtol), read back as a user would."""
    path = tmp_path_factory.mktemp("map") / "map.zarr"
    lj.sweep_to_store(params, 1, THETA0, OMEGA, path, orbits=0.5, rtol=1e-7, progress=False)
    return lj.open_store(path).load()


def click(explorer, theta0, omega_ratio):
    """A left click on the map at ``(theta0, omega_ratio)``, through the canvas's own event dispatch."""
    explorer.figure.canvas.draw()
    x, y = explorer.map_ax.transData.transform((omega_ratio, theta0))
    event = MouseEvent("button_press_event", explorer.figure.canvas, x, y, button=1)
    explorer.figure.canvas.callbacks.process("button_press_event", event)


def test_a_click_runs_the_nearest_cell_again_with_the_maps_settings_and_a_second_compares(grid_map):
    ex = lj.explore(grid_map)
    assert ex.settings.options.rtol == 1e-7 and ex.settings.options.orbits == 0.5  # read back from the store
    click(ex, 0.05, -1.1)  # nearest grid point: (0.0, -1.0)
    (cell,) = ex.cells
    assert (cell.theta0, cell.omega_ratio) == (0.0, -1.0)
    stored = grid_map.sel(theta0=0.0, omega_ratio=-1.0)
    assert cell.motion == cell.stored == lj.Motion(int(stored["motion"]))
    # a regular run: the one-sample loop gives the batched map's diagnostics to the solver's tolerance
    assert float(cell.diagnostics.max_abs_angle) == pytest.approx(float(stored["max_abs_angle"]), rel=1e-4)
    assert float(cell.diagnostics.min_distance_01) == pytest.approx(float(stored["min_distance_01"]), rel=1e-3)
    # the panels draw the run: the angle panel holds the trajectory's unwrapped angle
    np.testing.assert_allclose(ex.angle_ax.lines[0].get_ydata(), np.asarray(cell.trajectory.angle_rad))
    assert "class run again" in ex.info.value and cell.motion.label in ex.status.value
    click(ex, 0.6, -4.0)
    assert [(c.theta0, c.omega_ratio) for c in ex.cells] == [(0.0, -1.0), (0.6, -4.0)]
    assert ex.info.value.count("<th style") == 2 and len(ex.angle_ax.lines) == 2
    assert [m.get_xdata()[0] for m in ex.markers] == [-1.0, -4.0]
    click(ex, -0.6, 1.5)  # a third click drops the oldest
    assert [(c.theta0, c.omega_ratio) for c in ex.cells] == [(0.6, -4.0), (-0.6, 1.5)]
    ex.compare.value = False
    ex.theta0_box.value, ex.omega_box.value = 0.1, 0.4  # typed into the boxes, then "simulate" pressed
    ex.run_button.click()
    assert [(c.theta0, c.omega_ratio) for c in ex.cells] == [(0.0, 0.5)]
    click_outside = MouseEvent("button_press_event", ex.figure.canvas, 1, 1, button=1)
    assert ex.click(click_outside) is None and len(ex.cells) == 1
    ex.clear()
    assert ex.cells == [] and ex.info.value == ""


def test_the_explorer_and_the_page_refuse_what_is_not_a_grid_map(grid_map, tmp_path):
    with pytest.raises(TypeError, match="explore: expects a sweep dataset .* got ndarray"):
        lj.explore(np.zeros((3, 5)))
    with pytest.raises(TypeError, match="without the variable 'motion'"):
        lj.explore(grid_map.drop_vars("motion"))
    points = grid_map.stack(point=("theta0", "omega_ratio"))  # the layout of a paired sweep
    with pytest.raises(ValueError, match=r"to_html: expects a \(theta0, omega_ratio\) grid map"):
        plotting.to_html(points)
    with pytest.raises(ValueError, match="path .*: unknown page format '.txt'"):
        plotting.to_html(grid_map, tmp_path / "map.txt")


def chromium():
    """Headless Chromium through playwright, or a skip saying what is missing."""
    sync_api = pytest.importorskip("playwright.sync_api", reason="playwright is not installed (the extra 'test' has it)")
    browser = os.environ.get("LTSF_CHROMIUM") or shutil.which("chromium") or shutil.which("chromium-browser")
    if browser is None:
        pytest.skip("no Chromium on this machine: apt-get install chromium (.ci/run does), or set LTSF_CHROMIUM")
    return sync_api, browser




def test_the_page_in_a_real_browser_hover_shows_the_cell_and_a_tap_changes_the_trajectory_panel(grid_map, tmp_path):
    sync_api, browser = chromium()
    page_file = tmp_path / "map.html"
    html = plotting.to_html(grid_map, page_file)
    assert "<script src=" not in html and 'href="http' not in html  # self-contained: BokehJS inlined
    start = time.perf_counter()
    with sync_api.sync_playwright() as p:
        b = p.chromium.launch(executable_path=browser, args=["--no-sandbox"])
        page = b.new_page(viewport={"width": 1200, "height": 820})
        errors, requests = [], []
        page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
        page.on("pageerror", lambda e: errors.append(str(e)))
        page.on("request", lambda r: requests.append(r.url) if not r.url.startswith(("file:", "data:", "blob:")) else None)
        page.goto(page_file.as_uri())
        page.wait_for_function("() => window.Bokeh && Bokeh.index.roots.length > 0 && (" + FIND_VIEW_JS + ")('map')")
        # hover a cell: the tooltip names that cell's start, class and diagnostics, as the dataset has them
        cell = grid_map.sel(theta0=0.6, omega_ratio=-4.0)
        page.mouse.move(*page.evaluate(PIXEL_JS, ["map", -4.0, 0.6]))
        tip = page.locator("div.bk-tooltip-content").first
        tip.wait_for(timeout=5000)
        text = tip.inner_text()
        assert "theta0 (rad):\t0.6000" in text and "omega0/Omega:\t-4.0000" in text, text
        assert f"class:\t{lj.Motion(int(cell['motion'])).label}" in text, text
        assert f"max |alpha| (rad):\t{float(cell['max_abs_angle']):.3f}" in text, text
        # tap a ringed cell other than the one shown: the panel's text and trajectory change
        rings = page.evaluate("() => Bokeh.documents[0].get_model_by_name('examples').data_source.data.label")
        assert len(rings) == len(set(np.asarray(grid_map["motion"]).ravel().tolist()) - {int(lj.Motion.FAILED)})
        about = lambda: page.evaluate("() => Bokeh.documents[0].get_model_by_name('about').text")
        shown = lambda: page.evaluate("() => Array.from(Bokeh.documents[0].get_model_by_name('plane').renderers[0].data_source.data.a1).slice(0, 5)")
        before_text, before_a1 = about(), shown()
        panel = page.locator(".bk-Figure").nth(1)
        before_png = panel.screenshot()
        target = page.evaluate("() => { const d = Bokeh.documents[0].get_model_by_name('examples').data_source.data; return [d.omega_ratio[1], d.theta0[1], d.label[1]]; }")
        page.mouse.click(*page.evaluate(PIXEL_JS, ["map", target[0], target[1]]))
        page.wait_for_function("(label) => Bokeh.documents[0].get_model_by_name('about').text.includes(label)", arg=target[2], timeout=5000)
        assert about() != before_text and shown() != before_a1
        assert panel.screenshot() != before_png  # what a person sees changed
        page.screenshot(path=str(tmp_path / "page.png"))
        b.close()
    elapsed = time.perf_counter() - start
    assert errors == [], errors
    assert requests == [], requests
    print(f"browser steps: {elapsed:.1f} s")


def test_the_command_line_writes_the_page_and_the_animation(tmp_path, capsys):
    """``ltsf domain --html`` and ``ltsf simulate --animate``, end to end in this process."""
    page, gif = tmp_path / "map.html", tmp_path / "run.gif"
    assert cli.main(["domain", "--theta0=-0.6:0.6:3", "--omega=-4:1.5:5", "--orbits", "0.5", "--rtol", "1e-7",
                     "--quiet", "--html", str(page), "--examples", "1"]) == 0
    assert f"wrote {page}" in capsys.readouterr().out
    html = page.read_text()
    assert html.startswith("<!DOCTYPE html>") and "Bokeh" in html and "ringed cells" in html
    assert cli.main(["simulate", "--orbits", "0.25", "--theta0", "0.3", "--omega", "-2", "--animate", str(gif), "--fps", "8"]) == 0
    assert f"wrote {gif}" in capsys.readouterr().out
    assert Image.open(gif).n_frames == round(0.25 * 1.0 * 8) + 1
