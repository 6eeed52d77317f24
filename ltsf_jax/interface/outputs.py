"""Where the command line writes: every output path checked before anything is computed,
and a result that cannot be written where asked saved somewhere safe instead.

Plain Python (no JAX): the checks run right after the arguments are parsed.
"""

from __future__ import annotations

import importlib.util
import os
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

PLOT_FORMATS = ("png", "pdf", "svg", "jpg", "jpeg", "tif", "tiff", "eps", "ps", "webp")
"""File formats of ``--plot`` (matplotlib's, by the file's extension)."""
ANIMATION_FORMATS = ("gif", "mp4")
"""File formats of an animation (``--animate``, `ltsf_jax.plotting.animate`), by the file's extension."""
EXPLORE_EXTRA = "pip install 'ltsf_jax[explore]'"
"""What installs the optional packages of the animations, the explorer and the page."""


def _writable_folder(path: Path, flag: str) -> None:
    """The folder of ``path`` exists and takes a new file (tried: ``os.access`` says yes
    to root everywhere, /proc included)."""
    folder = path.parent if str(path.parent) else Path(".")
    if not folder.is_dir():
        raise ValueError(f"{flag} {path}: the folder {folder} does not exist")
    try:
        with tempfile.NamedTemporaryFile(dir=folder, prefix=".ltsf-probe-"):
            pass
    except OSError as err:
        raise ValueError(
            f"{flag} {path}: the folder {folder} does not take new files (a probe file there failed: "
            f"{err.strerror or err})"
        ) from None


def is_zarr_store(path: Path) -> bool:
    """A folder that holds a zarr group (v3 ``zarr.json`` or v2 ``.zgroup``)."""
    return path.is_dir() and ((path / "zarr.json").is_file() or (path / ".zgroup").is_file())


def check_zarr_output(path: str, flag: str = "--out") -> Path:
    """A zarr store to write whole: new in a writable folder, or an existing zarr store,
    which is replaced (the documented behaviour of ``--out``); anything else is refused."""
    return _zarr_target(path, flag, "; give a new path or an existing zarr store (which is replaced)")


def check_store_output(path: str, flag: str = "--store") -> Path:
    """A resumable store: new in a writable folder, or an existing zarr store to resume
    (whose settings are compared with this run's before any solve)."""
    return _zarr_target(path, flag, ", not a sweep store; give a new path or the store to resume")


def _zarr_target(path: str, flag: str, advice: str) -> Path:
    """``path`` if it is new in a writable folder or an existing writable zarr store;
    otherwise a `ValueError` naming ``flag``, ending in ``advice`` for a non-store."""
    p = Path(path).expanduser()
    if p.exists() and not is_zarr_store(p):
        what = "a folder that is not a zarr store" if p.is_dir() else "a file"
        raise ValueError(f"{flag} {p}: exists and is {what}{advice}")
    if p.exists() and not os.access(p, os.W_OK):
        raise ValueError(f"{flag} {p}: the existing store is not writable")
    _writable_folder(p, flag)
    return p


def check_plot_output(path: str, flag: str = "--plot") -> Path:
    """A figure file: a format of `PLOT_FORMATS` by its extension, in a writable folder
    (an existing file is replaced)."""
    return check_file_output(path, flag, PLOT_FORMATS, "figure")


def check_animation_output(path, flag: str = "--animate") -> Path:
    """An animation file: a format of `ANIMATION_FORMATS` by its extension, in a writable
    folder; an .mp4 also needs the ffmpeg of ``imageio-ffmpeg`` (a one-line `ImportError`
    says which extra installs it)."""
    p = check_file_output(path, flag, ANIMATION_FORMATS, "animation")
    if p.suffix.lower() == ".mp4" and importlib.util.find_spec("imageio_ffmpeg") is None:
        raise ImportError(
            f"{flag} {p}: an .mp4 needs ffmpeg from imageio-ffmpeg: {EXPLORE_EXTRA} (or write a .gif)"
        )
    return p


def check_html_output(path, flag: str = "--html") -> Path:
    """A page file (.html) in a writable folder; the page needs ``bokeh`` (a one-line
    `ImportError` says which extra installs it)."""
    p = check_file_output(path, flag, ("html", "htm"), "page")
    if importlib.util.find_spec("bokeh") is None:
        raise ImportError(f"{flag} {p}: an HTML page needs bokeh: {EXPLORE_EXTRA}")
    return p


def check_file_output(path, flag: str, formats: tuple[str, ...], what: str) -> Path:
    """``path`` if its extension is one of ``formats`` and its folder takes a new file (an
    existing file is replaced); otherwise a one-line `ValueError` naming ``flag``."""
    p = Path(path).expanduser()
    fmt = p.suffix.lower().lstrip(".")
    if fmt not in formats:
        raise ValueError(
            f"{flag} {p}: unknown {what} format {p.suffix or '(no extension)'!r}; use one of "
            + ", ".join(f".{f}" for f in formats)
        )
    if p.is_dir():
        raise ValueError(f"{flag} {p}: is a folder; give a file name")
    _writable_folder(p, flag)
    return p


def write_or_rescue(write: Callable[[Path], None], path: Path, flag: str) -> tuple[Path, str | None]:
    """``write(path)``; if that fails, ``write`` into a new temporary folder instead.

    Returns ``(where it was written, why the asked path failed or None)``: a result that
    took minutes to compute is never lost to a full disk or a permission changed meanwhile.
    """
    try:
        write(path)
        return path, None
    except Exception as err:  # noqa: BLE001 - any failure to write: rescue the result first, then report
        rescue = Path(tempfile.mkdtemp(prefix=f"ltsf-{time.strftime('%Y%m%d-%H%M%S')}-")) / path.name
        write(rescue)
        return rescue, f"{flag} {path}: could not be written ({type(err).__name__}: {err})"
