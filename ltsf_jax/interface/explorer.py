"""An explorer of a domain map in Jupyter: click a cell and its start is run again on the
spot (`ltsf_jax.interface.cells`) and shown beside the map: the trajectory in the
situation's plane, the angle and the tethers' strain over time, the class's diagnostics
and an animation; a second click compares two cells.

Clicks need an interactive matplotlib backend in the notebook (``%matplotlib widget``,
from ``ipympl``); with the static inline backend the figure is redrawn after each
selection and the cells are chosen with the boxes above it. The same callbacks are driven
from Python by `Explorer.select` and `Explorer.click`.
"""

from __future__ import annotations

import html
import math

import matplotlib
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.backend_bases import MouseEvent
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from ..analyses.schema import map_settings
from .animation import animate
from .cells import Cell, diagnostics_rows, run_cell, strains
from .outputs import EXPLORE_EXTRA
from .plotting import domain_map, plane_km

SELECTION_COLOURS = ("black", "magenta")
"""The first and second selected cell, on the map and in the panels."""


def widgets_module():
    """``ipywidgets``, or a one-line `ImportError` saying which extra installs it."""
    try:
        import ipywidgets  # optional (the extra 'explore'): the rest of the package runs without it
    except ImportError:
        raise ImportError(f"the explorer needs ipywidgets: {EXPLORE_EXTRA}") from None
    return ipywidgets


class Explorer:
    """The explorer of one map (module docstring); build it with `explore`.

    **Attributes:** ``figure`` (the map and the panels); ``cells``: the selected `Cell`
    runs, oldest first, at most two; ``widget``: the ipywidgets box shown in Jupyter.
    """

    def __init__(self, ds, *, compare: bool = True, animation: bool = False, n_save: int | None = None):
        self.settings = map_settings(ds, "explore")
        self.ds, self.n_save = ds, n_save
        self.cells: list[Cell] = []
        w = widgets_module()
        # ipympl's backend (%matplotlib widget): the canvas is itself a widget that takes clicks
        self.live = "ipympl" in matplotlib.get_backend()
        if self.live:
            with plt.ioff():
                self.figure = plt.figure(figsize=(14, 5), layout="constrained")
        else:  # a figure of its own, drawn into `output`, never a second time by pyplot
            self.figure = Figure(figsize=(14, 5), layout="constrained")
            FigureCanvasAgg(self.figure)
        grid = self.figure.add_gridspec(2, 3, width_ratios=[1.3, 1, 1.2])
        self.map_ax = self.figure.add_subplot(grid[:, 0])
        self.plane_ax = self.figure.add_subplot(grid[:, 1])
        self.angle_ax = self.figure.add_subplot(grid[0, 2])
        self.strain_ax = self.figure.add_subplot(grid[1, 2], sharex=self.angle_ax)
        domain_map(ds, ax=self.map_ax)
        self.markers = [
            self.map_ax.plot([], [], "o", mfc="none", ms=12, mew=2.5, color=c)[0] for c in SELECTION_COLOURS
        ]
        self.figure.canvas.mpl_connect("button_press_event", self.click)

        th, om = np.asarray(ds["theta0"]), np.asarray(ds["omega_ratio"])
        self.theta0_box = w.BoundedFloatText(
            value=float(th[len(th) // 2]),
            min=float(th.min()),
            max=float(th.max()),
            step=0.01,
            description="theta0 (rad)",
        )
        self.omega_box = w.BoundedFloatText(
            value=float(om[len(om) // 2]),
            min=float(om.min()),
            max=float(om.max()),
            step=0.05,
            description="omega0/Omega",
        )
        self.run_button = w.Button(description="simulate", tooltip="run the nearest cell of the map")
        self.run_button.on_click(lambda _: self.select(self.theta0_box.value, self.omega_box.value))
        clear = w.Button(description="clear")
        clear.on_click(lambda _: self.clear())
        self.compare = w.Checkbox(value=compare, description="compare (keep the previous cell)")
        self.animate = w.Checkbox(value=animation, description="animate")
        self.animate.observe(lambda _: self.show(), "value")
        self.status = w.HTML("click a cell of the map (or type a start and press simulate)")
        self.info = w.HTML()
        self.movie = w.Output()
        self.output = None if self.live else w.Output()  # where a static backend's figure is drawn
        controls = w.HBox(
            [self.theta0_box, self.omega_box, self.run_button, clear, self.compare, self.animate]
        )
        self.widget = w.VBox(
            [controls, self.status, self.output or self.figure.canvas, self.info, self.movie]
        )
        self.refresh()

    def click(self, event: MouseEvent) -> Cell | None:
        """The figure's click callback: a click on the map selects the cell under it."""
        if event.inaxes is not self.map_ax or event.xdata is None or event.ydata is None:
            return None
        return self.select(float(event.ydata), float(event.xdata))

    def select(self, theta0: float, omega_ratio: float) -> Cell | None:
        """Run the map's cell nearest ``(theta0, omega_ratio)`` and show it beside the
        previous one (``compare`` on) or instead of it. A run that raises is reported in
        the status line; the cells already shown are kept."""
        self.status.value = f"running theta0 = {theta0:.3f}, omega0/Omega = {omega_ratio:.3f} ..."
        try:
            cell = run_cell(self.ds, self.settings, theta0, omega_ratio, n_save=self.n_save)
        except Exception as err:  # noqa: BLE001 - a failed run is shown, never raised into the widget loop
            self.status.value = f"<b>this run failed:</b> {html.escape(f'{type(err).__name__}: {err}')}"
            return None
        self.cells = (self.cells[-1:] if self.compare.value else []) + [cell]
        self.status.value = (
            html.escape(cell.label)
            + ("" if cell.stored == cell.motion else f" (the map has it {cell.stored.label})")
            + ("" if cell.trajectory.success else " (the trajectory's solve did not finish)")
        )
        self.refresh()
        return cell

    def clear(self) -> None:
        """Forget the selected cells."""
        self.cells = []
        self.status.value = "click a cell of the map (or type a start and press simulate)"
        self.refresh()

    def refresh(self) -> None:
        """Redraw the panels and the table for ``cells``."""
        for ax in (self.plane_ax, self.angle_ax, self.strain_ax):
            ax.clear()
        lengths = self.settings.params.rest_lengths_m
        for marker in self.markers:
            marker.set_data([], [])
        for k, (cell, colour) in enumerate(zip(self.cells, SELECTION_COLOURS)):
            self.markers[k].set_data([cell.omega_ratio], [cell.theta0])
            traj = cell.trajectory
            orbits = np.asarray(traj.t_s) * traj.orbit_rate_rad_s / (2.0 * math.pi)
            rel = plane_km(traj)
            z = 3 - k  # the first cell on top: a swing's arcs stay visible over a spin's circle
            self.plane_ax.plot(
                rel[:, 0, 0],
                rel[:, 0, 1],
                lw=0.8,
                color=colour,
                zorder=z,
                label=f"{k + 1}: {cell.motion.label}",
            )
            self.plane_ax.plot(rel[:, 1, 0], rel[:, 1, 1], lw=0.8, color=colour, ls=":", zorder=z)
            self.angle_ax.plot(orbits, np.asarray(traj.angle_rad), lw=0.8, color=colour, zorder=z)
            eps = strains(traj, lengths)
            self.strain_ax.plot(orbits, eps[:, 0], lw=0.7, color=colour, zorder=z)
            self.strain_ax.plot(orbits, eps[:, 1], lw=0.7, color=colour, ls=":", zorder=z)
        self.plane_ax.plot([0], [0], "ko", ms=4)
        self.plane_ax.set(
            xlabel="in-plane a (km)", ylabel="in-plane b (km)", title="S1 (solid), S2 (dotted) relative to S0"
        )
        self.plane_ax.set_aspect("equal", adjustable="datalim")
        if self.cells:
            self.plane_ax.legend(fontsize="small", loc="upper right")
        self.angle_ax.set(ylabel=r"$\alpha$ (rad)", title="angle and strain (S1 solid, S2 dotted)")
        self.strain_ax.axhline(0.0, color="0.5", lw=0.5)
        self.strain_ax.set(xlabel="t (orbits)", ylabel="strain $d/L - 1$")
        self.info.value = self.table()
        self.show()

    def table(self) -> str:
        """The selected cells' diagnostics as an HTML table, one column per cell."""
        if not self.cells:
            return ""
        rows = [diagnostics_rows(c) for c in self.cells]
        head = "".join(
            f'<th style="color:{colour}">theta0 = {c.theta0:.3f}, omega0/Omega = {c.omega_ratio:.3f}</th>'
            for c, colour in zip(self.cells, SELECTION_COLOURS)
        )
        body = "".join(
            f"<tr><td>{name}</td>" + "".join(f"<td>{r[k][1]}</td>" for r in rows) + "</tr>"
            for k, (name, _) in enumerate(rows[0])
        )
        return f"<table><tr><th></th>{head}</tr>{body}</table>"

    def show(self) -> None:
        """Draw the figure into the widget (and the latest cell's animation if asked)."""
        # IPython comes with ipywidgets, which the explorer was built with
        from IPython.core.display import HTML
        from IPython.core.getipython import get_ipython
        from IPython.display import display

        if self.output is None:
            self.figure.canvas.draw_idle()
        if get_ipython() is None:  # a script or the tests: nowhere to show the figure or the animation
            return
        if self.output is not None:
            self.output.clear_output(wait=True)
            with self.output:
                display(self.figure)
        self.movie.clear_output()
        if self.animate.value and self.cells:
            with self.movie:
                display(HTML(animate(self.cells[-1].trajectory, title=self.cells[-1].label).to_html5()))

    def _ipython_display_(self):
        from IPython.display import display  # called by IPython only, so it is there

        display(self.widget)


def explore(ds, *, compare: bool = True, animation: bool = False, n_save: int | None = None) -> Explorer:
    """An `Explorer` of the ``(theta0, omega_ratio)`` map ``ds`` (`ltsf_jax.sweep`, or a
    store read by `ltsf_jax.open_store`); shows itself in Jupyter.

    ``compare``: a click keeps the previous cell beside the new one; ``animation``: show an
    animation of the latest cell; ``n_save``: samples of each trajectory (default 400 per
    orbit). Each cell runs with the map's own parameters and settings."""
    return Explorer(ds, compare=compare, animation=animation, n_save=n_save)
