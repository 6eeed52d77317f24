"""Animations of a trajectory: the bodies and tethers moving, drawn slack or taut by their
strain, with a trail and the time in orbits; to GIF (pillow), MP4 (ffmpeg, from
``imageio-ffmpeg``) or inline in Jupyter (an HTML5 video, or matplotlib's player by ``to_jshtml``).
"""

from __future__ import annotations

import base64
import importlib.util
import math
import tempfile
import warnings
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import matplotlib as mpl
import numpy as np
from matplotlib.animation import FuncAnimation
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.cm import ScalarMappable
from matplotlib.colors import Normalize
from matplotlib.figure import Figure
from PIL import Image

from ..solvers.integrate import Trajectory
from .outputs import check_animation_output

TILT_FOR_3D_RAD = 0.05
"""A trajectory whose tethers leave the situation's plane by more than this is drawn in 3-D."""
BODY_COLOURS = ("k", "C0", "C3")
STRAIN_CMAP = "plasma"


class Animation:
    """A trajectory's animation (`animate`): ``frames`` frames at ``fps``, frame ``k``
    showing the state at ``times_orbits[k]`` (``Omega t / 2 pi``).

    ``save(path)`` writes a GIF or an MP4; in Jupyter it shows itself inline as an HTML5
    video with its own controls (``to_html5``; a looping GIF where ffmpeg is missing);
    ``to_jshtml()`` gives matplotlib's JavaScript player instead (slower: it redraws the
    whole figure per frame). ``draw(k)`` draws frame ``k`` and returns the drawn S0, S1, S2
    positions (km, in the axes' coordinates).

    Frames are rendered by blitting: the axes, ticks and colour bar are drawn once, then
    only the bodies, tethers, trails and clock per frame.
    """

    def __init__(self, figure: Figure, artists: list, frames: int, fps: int, times_orbits, draw):
        self.figure, self.artists, self.frames, self.fps = figure, artists, frames, fps
        self.times_orbits = times_orbits
        self.draw = draw

    def rgb_frames(self) -> Iterator[np.ndarray]:
        """Each frame as an ``(height, width, 3)`` uint8 array (even sizes, for video)."""
        canvas = self.figure.canvas
        for a in self.artists:
            a.set_visible(False)
        canvas.draw()
        background = canvas.copy_from_bbox(self.figure.bbox)  # pyright: ignore[reportAttributeAccessIssue]
        for a in self.artists:
            a.set_visible(True)
        for k in range(self.frames):
            canvas.restore_region(background)  # pyright: ignore[reportAttributeAccessIssue]
            self.draw(k)
            for a in self.artists:
                self.figure.draw_artist(a)
            rgb = np.asarray(canvas.buffer_rgba())[..., :3]  # pyright: ignore[reportAttributeAccessIssue]
            h, w = rgb.shape[0] // 2 * 2, rgb.shape[1] // 2 * 2
            yield rgb[:h, :w].copy()

    def save(self, path) -> Path:
        """Write the animation to ``path``: .gif (pillow) or .mp4 (H.264, by the ffmpeg of
        ``imageio-ffmpeg``)."""
        p = check_animation_output(path, "path")
        if p.suffix.lower() == ".gif":
            frames = [Image.fromarray(f) for f in self.rgb_frames()]
            # one palette for all frames, from the first (whose colour bar holds every strain colour)
            palette = frames[0].quantize(256, method=Image.Quantize.FASTOCTREE)
            images = [f.quantize(palette=palette, dither=Image.Dither.NONE) for f in frames]
            images[0].save(
                p,
                save_all=True,
                append_images=images[1:],
                duration=round(1000.0 / self.fps),
                loop=0,
                optimize=False,
            )
            return p
        import imageio_ffmpeg  # optional: check_animation_output above said which extra installs it

        frames = self.rgb_frames()
        first = next(frames)
        # JAX warns at every fork; ffmpeg runs in a child process that uses no JAX
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", "os.fork", RuntimeWarning)
            writer = imageio_ffmpeg.write_frames(
                str(p),
                (first.shape[1], first.shape[0]),
                fps=self.fps,
                codec="libx264",
                macro_block_size=1,
                pix_fmt_out="yuv420p",
                output_params=["-loglevel", "error"],
            )
            writer.send(None)
        writer.send(first)
        for f in frames:
            writer.send(f)
        writer.close()
        return p

    def to_html5(self) -> str:
        """An HTML5 ``<video>`` element with the MP4 embedded (a looping ``<img>`` GIF where
        ffmpeg is missing)."""
        with tempfile.TemporaryDirectory() as tmp:
            if importlib.util.find_spec("imageio_ffmpeg") is not None:
                kind, mime, tag = (
                    "mp4",
                    "video/mp4",
                    '<video controls autoplay loop src="data:{};base64,{}"></video>',
                )
            else:
                kind, mime, tag = "gif", "image/gif", '<img src="data:{};base64,{}"/>'
            path = self.save(Path(tmp) / f"animation.{kind}")
            return tag.format(mime, base64.b64encode(path.read_bytes()).decode("ascii"))

    def to_jshtml(self) -> str:
        """matplotlib's JavaScript player with every frame embedded (``FuncAnimation.to_jshtml``)."""
        animation = FuncAnimation(self.figure, self.draw, frames=self.frames, interval=1000.0 / self.fps)
        with mpl.rc_context({"animation.embed_limit": 200.0}):
            return animation.to_jshtml(fps=self.fps)

    def _repr_html_(self) -> str:
        return self.to_html5()


def animate(
    traj: Trajectory,
    path=None,
    *,
    rest_lengths_m: tuple[float, float] | None = None,
    fps: int = 20,
    seconds_per_orbit: float = 1.0,
    trail_orbits: float = 0.25,
    three_d: bool | None = None,
    title: str | None = None,
    dpi: float = 100.0,
) -> Animation:
    """Animate ``traj``: S0, S1, S2 and the tethers S0–S1, S0–S2 in the orbital frame (km),
    in the situation's plane, or in 3-D where a tether leaves it by more than
    `TILT_FOR_3D_RAD` (``three_d`` forces either). A taut segment is a solid line coloured by
    its strain ``d/l - 1``; a slack one is dashed grey. A tether with mass is drawn through
    its beads (``traj.segments``, docs/model.md §10), the beads as small dots. Each
    sub-satellite leaves a trail of the last ``trail_orbits`` orbits.

    **Arguments:** ``path`` (.gif or .mp4; optional: written at once); ``rest_lengths_m``
    (massless tethers' ``L1, L2``; default the trajectory's own ``segments``); ``fps``
    frames per second; the animation
    lasts ``seconds_per_orbit`` per orbit of the trajectory, so it has
    ``round(orbits * seconds_per_orbit * fps) + 1`` frames, the states in between linearly
    interpolated from the samples.

    Returns an `Animation`, shown inline in Jupyter.
    """
    target = None if path is None else check_animation_output(path, "path")
    if int(fps) != fps or fps < 1:
        raise ValueError(f"fps: must be a whole number of frames per second >= 1, got {fps}")
    if not (math.isfinite(seconds_per_orbit) and seconds_per_orbit > 0):
        raise ValueError(f"seconds_per_orbit: must be finite and > 0, got {seconds_per_orbit}")
    fps = int(fps)
    t_orbits = np.asarray(traj.t_s) * traj.orbit_rate_rad_s / (2.0 * math.pi)
    frames = int(round(t_orbits[-1] * seconds_per_orbit * fps)) + 1
    times = np.linspace(t_orbits[0], t_orbits[-1], frames)
    pos = np.asarray(traj.positions_m) / 1e3
    segments = traj.tether_segments
    near, far = (np.array([s[k] for s in segments]) for k in (0, 1))
    if rest_lengths_m is None:
        strain = np.asarray(traj.segment_strains)
    else:  # massless tethers of the given lengths
        strain = np.asarray(traj.tether_distances_m) / np.asarray(rest_lengths_m, float) - 1.0
    where = np.interp(times, t_orbits, np.arange(len(t_orbits), dtype=float))  # fractional sample index
    below = np.minimum(where.astype(int), len(t_orbits) - 2)

    def at(series, k):  # the samples linearly interpolated to frame k's time
        w = where[k] - below[k]
        return (1.0 - w) * series[below[k]] + w * series[below[k] + 1]

    if three_d is None:
        three_d = bool(np.nanmax(np.abs(np.asarray(traj.tilt_rad))) > TILT_FOR_3D_RAD)
    basis = np.asarray(traj.situation.basis)  # (2, 3): the plane's axes e_a, e_b
    if three_d:
        axes_of = np.eye(3)
        names = ("x (km)", "y (km)", "z (km)")
    else:
        axes_of = basis
        names = tuple(
            f"{n} (km)" for n in {1: ("x", "z"), 2: ("y", "z"), 3: ("x", "-y")}[traj.situation.number]
        )
    xy = pos @ axes_of.T  # (n, bodies, 2 or 3)

    fig = Figure(figsize=(5.2, 5.0), dpi=dpi, layout="constrained")
    FigureCanvasAgg(fig)
    ax: Any = fig.add_subplot(projection="3d" if three_d else None)  # Axes, or Axes3D in 3-D
    lo, hi = np.nanmin(xy, axis=(0, 1)), np.nanmax(xy, axis=(0, 1))
    half = 0.55 * float(np.max(hi - lo)) + 1e-9
    mid = 0.5 * (lo + hi)
    for setter, c in zip((ax.set_xlim, ax.set_ylim, getattr(ax, "set_zlim", None)), mid):
        if setter is not None:
            setter(c - half, c + half)
    ax.set_xlabel(names[0])
    ax.set_ylabel(names[1])
    if three_d:
        ax.set_zlabel(names[2])
    else:
        ax.set_aspect("equal")
    ax.set_title(title or f"situation {traj.situation.number}")
    norm = Normalize(0.0, max(float(np.nanmax(strain)), 1e-6))
    cmap = mpl.colormaps[STRAIN_CMAP]
    fig.colorbar(ScalarMappable(norm, cmap), ax=ax, shrink=0.6, label="strain $d/L - 1$ (taut)")
    dims = xy.shape[-1]
    empty = [[] for _ in range(dims)]
    tethers = [ax.plot(*empty, lw=2)[0] for _ in segments]
    trails = [ax.plot(*empty, lw=0.7, alpha=0.6, color=BODY_COLOURS[k])[0] for k in (1, 2)]
    bodies = [ax.plot(*empty, "o", ms=7 if k == 0 else 5, color=BODY_COLOURS[k])[0] for k in range(3)]
    beads = ax.plot(*empty, ".", ms=3, color="0.3")[0]
    clock = (
        ax.text2D(0.02, 0.95, "", transform=ax.transAxes)
        if three_d
        else ax.text(0.02, 0.95, "", transform=ax.transAxes)
    )

    def put(line, points):  # points: (k, dims)
        line.set_data(points[:, 0], points[:, 1])
        if three_d:
            line.set_3d_properties(points[:, 2])

    def draw(k: int) -> np.ndarray:
        now = at(xy, k)  # (bodies, dims)
        eps = at(strain, k)
        for i, line in enumerate(tethers):
            put(line, now[[near[i], far[i]]])
            taut = eps[i] > 0.0
            line.set_color(cmap(norm(eps[i])) if taut else "0.6")
            line.set_linestyle("-" if taut else "--")
        window = (t_orbits >= times[k] - trail_orbits) & (t_orbits <= times[k])
        for i, line in enumerate(trails):
            put(line, xy[window, i + 1])
        for i, line in enumerate(bodies):
            put(line, now[i : i + 1])
        put(beads, now[3:])
        clock.set_text(f"t = {times[k]:.2f} orbits")
        return now[:3]

    draw(0)
    fig.canvas.draw()  # lays the figure out once: each frame then draws without re-solving the layout
    fig.set_layout_engine("none")
    result = Animation(fig, [*tethers, *trails, beads, *bodies, clock], frames, fps, times, draw)
    if target is not None:
        result.save(target)
    return result
