"""Animations: the frame count follows the documented rule, the first frame shows the bodies
where the trajectory has them (read back from the written GIF's pixels), taut tethers are
solid and slack ones dashed, an MP4 holds every frame; bad formats are refused at once."""

import matplotlib

matplotlib.use("Agg")

import equinox as eqx  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402
from PIL import Image  # noqa: E402

import ltsf_jax as lj  # noqa: E402
from ltsf_jax import plotting  # noqa: E402


@pytest.fixture(scope="module")
def traj(params):
    """A quarter orbit of a spin in situation 1 from an unstretched start (the tethers start slack, then go taut)."""
    return lj.simulate(params, 1, 0.3, -2.0, orbits=0.25, n_save=101)


def test_gif_has_the_documented_frames_and_its_first_frame_shows_the_bodies_where_they_are(traj, tmp_path):
    movie = plotting.animate(traj, tmp_path / "run.gif", fps=12, seconds_per_orbit=4.0)
    assert movie.frames == round(0.25 * 4.0 * 12) + 1 == 13
    np.testing.assert_allclose(movie.times_orbits[[0, -1]], [0.0, 0.25], atol=1e-12)
    gif = Image.open(tmp_path / "run.gif")
    assert gif.n_frames == movie.frames
    first = np.asarray(gif.convert("RGB"), dtype=float)
    # where the axes put S1 and S2 at t = 0 (positions from the trajectory, in the plane of situation 1: x, z)
    drawn = movie.draw(0)
    start = np.asarray(traj.positions_m[0]) @ np.asarray(traj.situation.basis).T / 1e3
    np.testing.assert_allclose(drawn, start, atol=1e-9)
    ax = movie.figure.axes[0]
    height = first.shape[0]
    for body, colour in ((1, "C0"), (2, "C3")):
        x, y = ax.transData.transform(start[body])
        patch = first[int(round(height - y)) - 2 : int(round(height - y)) + 3, int(round(x)) - 2 : int(round(x)) + 3]
        want = 255 * np.array(matplotlib.colors.to_rgb(colour))
        assert np.abs(patch - want).sum(axis=-1).min() < 40, (body, patch.reshape(-1, 3)[:3], want)


def test_taut_tethers_are_solid_and_coloured_by_strain_slack_ones_dashed_grey(traj, params):
    movie = plotting.animate(traj, fps=40, seconds_per_orbit=4.0)
    strain = np.asarray(traj.tether_distances_m) / params.rest_length_m - 1.0
    tethers = movie.figure.axes[0].lines[:2]
    seen = set()
    for k in range(movie.frames):
        movie.draw(k)
        eps = [np.interp(movie.times_orbits[k], np.asarray(traj.t_s) * params.orbit_rate_rad_s / (2 * np.pi), strain[:, i]) for i in (0, 1)]
        for line, e in zip(tethers, eps):
            style = line.get_linestyle()
            assert style == ("-" if e > 0 else "--"), (k, e, style)
            seen.add(style)
            if e <= 0:
                assert matplotlib.colors.to_hex(line.get_color()) == "#999999"
    assert seen == {"-", "--"}  # this run has both


def test_mp4_holds_every_frame_and_3d_is_drawn_on_3d_axes(traj, tmp_path):
    imageio_ffmpeg = pytest.importorskip("imageio_ffmpeg", reason="the extra 'explore' (imageio-ffmpeg) is not installed")
    movie = plotting.animate(traj, tmp_path / "run.mp4", fps=10, seconds_per_orbit=4.0, three_d=True)
    assert movie.figure.axes[0].name == "3d"
    frames, _ = imageio_ffmpeg.count_frames_and_secs(str(tmp_path / "run.mp4"))
    assert frames == movie.frames == 11
    assert "<video" in movie.to_html5()


def test_a_run_that_leaves_the_plane_is_drawn_in_3d_and_one_in_it_in_the_plane(traj):
    """The same run turned by 0.2 rad about the x axis (out of situation 1's x-z plane) gets 3-D axes."""
    c, s = np.cos(0.2), np.sin(0.2)
    turn = np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])
    tilted = eqx.tree_at(lambda t: t.positions_m, traj, traj.positions_m @ turn.T)
    assert float(np.max(np.abs(tilted.tilt_rad))) == pytest.approx(0.2, abs=1e-3)  # S1 near the z axis
    assert plotting.animate(tilted).figure.axes[0].name == "3d"
    assert plotting.animate(traj).figure.axes[0].name == "rectilinear"


def test_bad_animation_settings_are_refused_before_drawing(traj, tmp_path):
    with pytest.raises(ValueError, match=r"path .*run\.avi: unknown animation format '\.avi'; use one of \.gif, \.mp4"):
        plotting.animate(traj, tmp_path / "run.avi")
    with pytest.raises(ValueError, match="fps: must be a whole number"):
        plotting.animate(traj, fps=0)
    with pytest.raises(ValueError, match="the folder .* does not exist"):
        plotting.animate(traj, tmp_path / "missing" / "run.gif")
