"""A domain map as one self-contained HTML page (Bokeh, its JavaScript inlined: no server,
no network): hover a cell for its start, class and diagnostics; zoom and pan; a linked
panel with the trajectories of selected cells, run again (`ltsf_jax.interface.cells`)
and carried in the page.
"""

from __future__ import annotations

import html
import math
from typing import Any, cast

import numpy as np

from ..analyses.classify import Motion
from ..analyses.schema import map_settings
from .cells import Cell, diagnostics_rows, example_cells, run_cell, strains
from .outputs import EXPLORE_EXTRA, check_html_output
from .plotting import COLOURS, asymmetry, plane_km

TOOLTIP_FIELDS = (
    ("theta0 (rad)", "theta0", "{0.0000}"),
    ("omega0/Omega", "omega_ratio", "{0.0000}"),
    ("class", "label", ""),
    ("min distance / L", "min_distance", "{0.0000}"),
    ("max |alpha| (rad)", "max_abs_angle", "{0.000}"),
    ("spin sign changes", "spin_sign_changes", ""),
    ("slack fraction", "slack_fraction", "{0.00%}"),
    ("Jacobi drift", "jacobi_drift", "{%.1e}"),
    ("max tilt (rad)", "max_tilt", "{%.1e}"),
    ("run", "computed", ""),
)
"""The hover tooltip's rows: (label, column, Bokeh number format: numbro's, printf's where it
starts with %)."""
MAX_CELLS = 300_000
"""The most cells a page carries (a 512 x 512 map is 262,144; the page then weighs ~30 MB)."""


FIND_VIEW_JS = """(name) => { const find = (v) => { if (v.model && v.model.name === name) return v;
  for (const k of (typeof v.children === 'function' ? [...v.children()] : [])) {
    const f = find(k); if (f) return f; }
  return null; };
  for (const v of Bokeh.index.roots) { const f = find(v); if (f) return f; } return null; }"""
"""For a browser driving the page (playwright, selenium): JavaScript that finds the rendered
view of the page's figure named ``name`` (``"map"``, ``"plane"``, ``"strain"``), or null
while the page is still rendering."""
PIXEL_JS = (
    "([name, x, y]) => { const v = ("
    + FIND_VIEW_JS
    + """)(name);
  const r = v.canvas_view.el.getBoundingClientRect();
  return [r.left + v.frame.x_scale.compute(x), r.top + v.frame.y_scale.compute(y)]; }"""
)
"""JavaScript giving the page coordinates (px) of the data point ``(x, y)`` of the figure
``name``: where a mouse would hover or click it."""


def bokeh_modules():
    """``bokeh``, or a one-line `ImportError` saying which extra installs it."""
    try:
        import bokeh  # optional (the extra 'explore'): only the page needs it
    except ImportError:
        raise ImportError(f"an HTML page needs bokeh: {EXPLORE_EXTRA}") from None
    return bokeh


def cell_columns(ds) -> dict[str, np.ndarray]:
    """The map's cells as flat columns: the start, the cell's size in both axes, the class
    (code, label, colour) and the diagnostics of the tooltip."""
    th, om = np.asarray(ds["theta0"], float), np.asarray(ds["omega_ratio"], float)
    size = lambda v: np.gradient(v) if len(v) > 1 else np.ones(1)
    T, W = np.meshgrid(th, om, indexing="ij")
    dT, dW = np.meshgrid(size(th), size(om), indexing="ij")
    motion = np.asarray(ds["motion"]).astype(int)
    value = lambda name: np.asarray(ds[name], float).ravel() if name in ds else np.full(motion.size, np.nan)
    computed = np.asarray(ds["computed"]).ravel() if "computed" in ds else np.ones(motion.size, int)
    return {
        "theta0": T.ravel(),
        "omega_ratio": W.ravel(),
        "height": dT.ravel(),
        "width": dW.ravel(),
        "motion": motion.ravel(),
        "label": np.array([Motion(m).label for m in motion.ravel()]),
        "colour": np.array([COLOURS[Motion(m)] for m in motion.ravel()]),
        "min_distance": np.minimum(value("min_distance_01"), value("min_distance_02")),
        "max_abs_angle": value("max_abs_angle"),
        "spin_sign_changes": np.asarray(ds["spin_sign_changes"]).ravel(),
        "slack_fraction": value("slack_fraction"),
        "jacobi_drift": value("jacobi_drift"),
        "max_tilt": value("max_tilt"),
        "computed": np.where(computed > 0, "solved", "inferred from its neighbours"),
    }


def example_columns(cells: list[Cell], rest_lengths_m, points: int) -> dict[str, list]:
    """The selected cells' trajectories, ``points`` samples each: S1 and S2 relative to S0
    in the situation's plane (km), the time (orbits) and each tether's strain."""
    out: dict[str, list] = {k: [] for k in ("theta0", "omega_ratio", "label", "colour", "text")}
    out |= {k: [] for k in ("t", "a1", "b1", "a2", "b2", "strain1", "strain2")}
    for cell in cells:
        traj = cell.trajectory
        keep = np.unique(np.linspace(0, len(traj.t_s) - 1, points).round().astype(int))
        ab = plane_km(traj)[keep]
        eps = strains(traj, rest_lengths_m)[keep]
        rows = "".join(f"<tr><td>{n}</td><td>{html.escape(v)}</td></tr>" for n, v in diagnostics_rows(cell))
        out["theta0"].append(cell.theta0)
        out["omega_ratio"].append(cell.omega_ratio)
        out["label"].append(cell.label)
        out["colour"].append(COLOURS[cell.motion])
        out["text"].append(f"<b>{html.escape(cell.label)}</b><table>{rows}</table>")
        out["t"].append(np.asarray(traj.t_s)[keep] * traj.orbit_rate_rad_s / (2.0 * math.pi))
        for k in (1, 2):
            out[f"a{k}"].append(ab[:, k - 1, 0])
            out[f"b{k}"].append(ab[:, k - 1, 1])
            out[f"strain{k}"].append(eps[:, k - 1])
    return out


SHOW_EXAMPLE = """
const i = examples.selected.indices.length ? examples.selected.indices[0] : null;
if (i === null) { return; }
const d = examples.data;
shown.data = {t: d.t[i], a1: d.a1[i], b1: d.b1[i], a2: d.a2[i], b2: d.b2[i],
              strain1: d.strain1[i], strain2: d.strain2[i]};
about.text = d.text[i];
if (picker.value !== d.label[i]) { picker.value = d.label[i]; }
"""
"""The page's callback: copy the selected example's trajectory into the panel."""
PICK_EXAMPLE = """
const i = examples.data.label.indexOf(picker.value);
if (i >= 0 && (examples.selected.indices.length !== 1 || examples.selected.indices[0] !== i)) {
  examples.selected.indices = [i];
}
"""


def to_html(
    ds,
    path=None,
    *,
    examples_per_class: int = 1,
    cells: list[tuple[float, float]] | None = None,
    points: int = 800,
    title: str | None = None,
) -> str:
    """The map ``ds`` (`ltsf_jax.sweep` or a store) as one self-contained HTML page
    (module docstring); written to ``path`` if given, and returned.

    The trajectory panel carries ``examples_per_class`` cells of each class present
    (`ltsf_jax.interface.cells.example_cells`), or the grid points nearest ``cells``
    (``(theta0, omega_ratio)`` pairs), each run again with the map's settings and kept at
    ``points`` samples. They are ringed on the map: tap one (or pick it in the list) and
    the panel shows its trajectory and diagnostics.
    """
    settings = map_settings(ds, "to_html")
    target = None if path is None else check_html_output(path, "path")  # before any run
    bokeh_modules()
    # optional, checked on the line above
    from bokeh.embed import file_html
    from bokeh.layouts import column, row
    from bokeh.models import ColumnDataSource, CustomJS, Div, HoverTool, Select, TapTool
    from bokeh.plotting import figure
    from bokeh.resources import INLINE

    if int(ds["motion"].size) > MAX_CELLS:
        raise ValueError(
            f"to_html: the map has {int(ds['motion'].size)} cells, more than the page's {MAX_CELLS}"
        )
    starts = cells if cells is not None else example_cells(ds, examples_per_class)
    runs = [run_cell(ds, settings, th, om) for th, om in starts]
    if not runs:
        raise ValueError("to_html: no cell to show in the trajectory panel (every run of the map failed)")
    grid = ColumnDataSource(cast(Any, cell_columns(ds)))
    examples = ColumnDataSource(cast(Any, example_columns(runs, settings.params.rest_lengths_m, points)))
    first = {
        k: v[0] for k, v in examples.data.items() if k in ("t", "a1", "b1", "a2", "b2", "strain1", "strain2")
    }
    shown = ColumnDataSource(first)

    sit, horizon = settings.situation, settings.options.orbits
    heading = title or f"situation {sit}{asymmetry(ds.attrs)}: {horizon:g} orbits"
    fig_map = figure(
        title=heading,
        name="map",
        width=640,
        height=520,
        x_axis_label="omega0/Omega",
        y_axis_label="theta0 (rad)",
        tools="pan,wheel_zoom,box_zoom,reset,save",
        active_scroll="wheel_zoom",
    )
    cells_renderer = fig_map.rect(
        "omega_ratio",
        "theta0",
        "width",
        "height",
        source=grid,
        fill_color="colour",
        line_color=None,
        legend_field="label",
    )
    legend = fig_map.legend[0]
    legend.orientation = "horizontal"
    fig_map.add_layout(legend, "below")  # beside the map, not over its cells
    ringed = fig_map.scatter(
        "omega_ratio",
        "theta0",
        source=examples,
        size=16,
        marker="circle",
        fill_alpha=0.0,
        line_color="black",
        line_width=2.5,
        selection_line_color="white",
        nonselection_line_alpha=0.8,
        name="examples",
    )
    fig_map.add_tools(
        HoverTool(
            renderers=[cells_renderer],
            tooltips=[(n, f"@{c}{f}") for n, c, f in TOOLTIP_FIELDS],
            formatters={f"@{c}": "printf" for _, c, f in TOOLTIP_FIELDS if f.startswith("{%")},
        ),
        TapTool(renderers=[ringed]),
    )
    plane = figure(
        title="S1 (solid), S2 (dashed) relative to S0, km",
        name="plane",
        width=420,
        height=300,
        match_aspect=True,
        tools="pan,wheel_zoom,reset",
    )
    plane.line("a1", "b1", source=shown, line_width=1.2, color="#1f77b4")
    plane.line("a2", "b2", source=shown, line_width=1.2, color="#d62728", line_dash="dashed")
    plane.scatter([0.0], [0.0], size=6, color="black")
    strain = figure(
        title="strain d/L - 1 (negative: slack)",
        name="strain",
        width=420,
        height=200,
        x_axis_label="t (orbits)",
        tools="pan,wheel_zoom,reset",
    )
    strain.line("t", "strain1", source=shown, color="#1f77b4")
    strain.line("t", "strain2", source=shown, color="#d62728", line_dash="dashed")
    about = Div(text=str(examples.data["text"][0]), name="about", width=420)
    picker = Select(
        title="ringed cells", value=examples.data["label"][0], options=list(examples.data["label"])
    )
    examples.selected.indices = [0]
    args = dict(examples=examples, shown=shown, about=about, picker=picker)
    examples.selected.js_on_change("indices", CustomJS(args=args, code=SHOW_EXAMPLE))
    picker.js_on_change("value", CustomJS(args=args, code=PICK_EXAMPLE))
    page = file_html(row(fig_map, column(picker, plane, strain, about)), INLINE, title=f"ltsf_jax: {heading}")
    if target is not None:
        target.write_text(page, encoding="utf-8")
    return page
