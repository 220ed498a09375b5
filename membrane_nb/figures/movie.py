"""``membrane-nb movie``: the sheet over a run's snapshot times, as a GIF or an MP4.

One frame per snapshot time (``observe.snapshot``), at most ``max_frames`` of them (evenly
spaced when there are more). Each cell is a dot at its position, coloured by a quantity of
:data:`membrane_nb.stats.CELL_QUANTITIES` on one colour scale for the whole movie, with velocity
arrows on a sub-lattice of at most :data:`ARROWS` x :data:`ARROWS` cells, also on one scale.
GIFs are written with matplotlib's Pillow writer (no system packages); MP4s with its ffmpeg
writer, using ``ffmpeg`` on the PATH or the binary of the ``imageio-ffmpeg`` package
(``pip install 'membrane_nb[movie]'``).
"""

from __future__ import annotations

import math
import shutil
from pathlib import Path
from typing import Any

import numpy as np
import xarray as xr

from ..drives import DRIVES
from ..files import atomic_write, check_output_file, claim_output
from ..params import SceneError
from ..stats import CELL_QUANTITIES, cell_quantity
from .common import label, plt_

FORMATS = (".gif", ".mp4")
# bounds on what one movie may ask for
MAX_FRAMES, MIN_WIDTH, MAX_WIDTH = 2000, 320, 1920
# a GIF is assembled in memory (RGBA frames): refuse one above this many bytes of frames
GIF_BYTES = 2**30
# arrows per side of the sub-lattice that carries velocity arrows
ARROWS = 24


def ffmpeg_path() -> str | None:
    """The ffmpeg binary: on the PATH, else imageio-ffmpeg's; None without either."""
    found = shutil.which("ffmpeg")
    if found:
        return found
    try:
        import imageio_ffmpeg
    except ImportError:
        return None
    try:
        return imageio_ffmpeg.get_ffmpeg_exe()
    except RuntimeError:  # pragma: no cover - the package without its binary
        return None


def frame_indices(n_times: int, max_frames: int) -> np.ndarray:
    """Which snapshot times become frames: all of them, or ``max_frames`` evenly spaced (first and last kept)."""
    if n_times <= max_frames:
        return np.arange(n_times)
    return np.unique(np.linspace(0, n_times - 1, max_frames).round().astype(int))


def _check(path: Path, out: Path, quantity: str, max_frames: int, width: int, fps: float) -> None:
    if out.suffix.lower() not in FORMATS:
        raise SceneError(f"-o {out}: a movie is .gif or .mp4, got {out.suffix or 'no suffix'!r}")
    if quantity not in CELL_QUANTITIES:
        raise SceneError(f"--color: must be one of {', '.join(CELL_QUANTITIES)}, got {quantity!r}")
    if not 2 <= max_frames <= MAX_FRAMES:
        raise SceneError(f"--max-frames: must be a whole number in 2..{MAX_FRAMES}, got {max_frames}")
    if not MIN_WIDTH <= width <= MAX_WIDTH:
        raise SceneError(f"--width: must be a whole number of pixels in {MIN_WIDTH}..{MAX_WIDTH}, got {width}")
    if not (0 < fps <= 60):
        raise SceneError(f"--fps: must be a number in (0, 60], got {fps:g}")
    if out.suffix.lower() == ".mp4" and ffmpeg_path() is None:
        raise SceneError(
            f"-o {out}: writing MP4 needs ffmpeg (not on the PATH, and imageio-ffmpeg is not installed: "
            "pip install 'membrane_nb[movie]'); or write a .gif"
        )


def movie(
    path: str | Path,
    out: str | Path,
    quantity: str = "speed",
    realization: int = 0,
    max_frames: int = 200,
    width: int = 720,
    fps: float = 10.0,
    arrows: bool = True,
    progress: bool = True,
    force: bool = False,
) -> tuple[Path, int]:
    """Write a movie of the sheet of the run at ``path`` to ``out``; returns (the path, the frame count).

    Parameters
    ----------
    path : str or Path
        A run's netCDF file with ``position`` and ``velocity`` at two or more snapshot times.
    out : str or Path
        ``NAME.gif`` or ``NAME.mp4``; refused if it exists, unless ``force``.
    quantity : str
        The cell colour, one of :data:`membrane_nb.stats.CELL_QUANTITIES`.
    realization : int
        Which realization to show (its value of the ``realization`` coordinate).
    max_frames : int
        At most this many frames (2 .. 2000).
    width : int
        Frame width in pixels (320 .. 1920); the height follows the sheet's shape, both even,
        and the fonts scale with it.
    fps : float
        Frames per second.
    arrows, progress : bool
        Draw velocity arrows; show a progress bar over the frames.

    Raises
    ------
    SceneError
        The input is not such a run, or a parameter is out of range; nothing is written.
    """
    from matplotlib import animation

    from . import open_input

    path, out = Path(path), Path(out)
    if out.suffix.lower() in FORMATS:  # a name without the suffix of a movie gets that error first
        check_output_file(out, force=force, inputs=[path], what="-o", example=f"sheet{out.suffix.lower()}")
    _check(path, out, quantity, max_frames, width, fps)
    example = f"sheet{out.suffix.lower()}"
    check_output_file(out, force=True, inputs=[path], what="-o", example=example)
    with claim_output(out):  # one process writes this movie; a second is refused at once
        check_output_file(out, force=force, inputs=[path], what="-o", example=example)
        kind, ds = open_input(path)
        try:
            if kind != "run" or not isinstance(ds, xr.Dataset):  # (a sweep over N opens as a DataTree)
                raise SceneError(f"{path}: is a sweep; a movie shows one run (a point file DIR/point-<key>.nc is one)")
            if "position" not in ds or "velocity" not in ds:
                raise SceneError(f"{path}: a movie needs position and velocity (observe.snapshot)")
            if ds.sizes["t_snapshot"] < 2:
                raise SceneError(
                    f"{path}: a movie needs at least 2 snapshot times (observe.snapshot.times), this run has "
                    f"{ds.sizes['t_snapshot']}"
                )
            reals = ds["realization"].values
            if realization not in reals:
                raise SceneError(
                    f"--realization {realization}: not in this run (realizations {reals.min()}..{reals.max()})"
                )
            one = ds.sel(realization=[realization])
            try:
                colour = cell_quantity(one, quantity).isel(realization=0)
            except ValueError as exc:
                raise SceneError(f"--color {quantity}: {exc}") from None
            keep = frame_indices(ds.sizes["t_snapshot"], max_frames)
            pos = one["position"].isel(realization=0, t_snapshot=keep).values  # (frames, cell, component)
            vel = one["velocity"].isel(realization=0, t_snapshot=keep).values
            colour = colour.isel(t_snapshot=keep)
            times = one["t_snapshot"].values[keep]
            ds_cells = ds.sizes["cell"]
            N = int(round(math.sqrt(ds_cells)))
            attrs_v = one["velocity"].attrs
            entry = DRIVES.get(str(ds.attrs.get("drive")))  # a file of a drive not registered here: none
            edge_rows = entry.edge_rows if entry is not None else 0
        finally:
            ds.close()

        y, x = pos[..., 1], pos[..., 0]
        vy, vx = vel[..., 1], vel[..., 0]
        # arrows on a sub-lattice, on one scale for the movie: a 99th-percentile arrow (the pulled edge's,
        # which is a few per cent of the arrows) spans 1.5 spacings
        stride = max(1, math.ceil(N / ARROWS))
        spacing = stride * math.sqrt(2.0)  # along Y, in a0
        sub = (np.arange(0, N, stride)[:, None] * N + np.arange(0, N, stride)[None, :]).ravel()
        fast = float(np.percentile(np.hypot(vx[:, sub], vy[:, sub]), 99)) if arrows else 0.0
        scale = fast / (1.5 * spacing) if fast > 0 else 1.0
        # the view: Y across, X down (row 0, the wound edge, at the top); every cell and arrow tip of every frame
        ys, xs = [y], [x]
        if arrows:
            ys.append(y[:, sub] + vy[:, sub] / scale)
            xs.append(x[:, sub] + vx[:, sub] / scale)
        pad = 1.0
        ylo, yhi = min(float(a.min()) for a in ys) - pad, max(float(a.max()) for a in ys) + pad
        xlo, xhi = min(float(a.min()) for a in xs) - pad, max(float(a.max()) for a in xs) + pad
        aspect = (xhi - xlo) / (yhi - ylo)
        w_px = width - width % 2
        h_px = int(min(max(w_px * aspect * 0.9 + 0.125 * w_px, 0.6 * w_px), 1.5 * w_px))
        h_px -= h_px % 2  # even sizes: the H.264 encoder needs them
        if out.suffix.lower() == ".gif" and len(keep) * w_px * h_px * 4 > GIF_BYTES:
            raise SceneError(
                f"-o {out}: {len(keep)} GIF frames of {w_px} x {h_px} pixels need "
                f"{len(keep) * w_px * h_px * 4 / 2**30:.1f} GiB of memory; lower --max-frames or --width, or write .mp4"
            )
        values = colour.values
        # the driven edge rows (the LDM's row 0; Drive.edge_rows) carry the drive's traction: scale the colours by
        # the other rows
        rows_in_scale = np.arange(ds_cells) // N >= min(edge_rows, N - 1)
        bulk = rows_in_scale if (edge_rows and quantity.startswith("traction")) else slice(None)
        lo, hi, cmap, extend = colour_scale(values[:, bulk], quantity)
        plt = plt_()
        dpi = 100
        unit = attrs_v.get("model_units", "a0/t0").split("/")[0]
        fonts: dict[str, Any] = {"font.size": 10 * min(max(w_px / 720, 0.7), 2.2)}  # rc settings
        if out.suffix.lower() == ".mp4":
            fonts["animation.ffmpeg_path"] = ffmpeg_path()
        with plt.rc_context(fonts):
            fig, ax = plt.subplots(figsize=(w_px / dpi, h_px / dpi), dpi=dpi, layout="constrained")
            ax.set_xlim(ylo, yhi)
            ax.set_ylim(xhi, xlo)
            ax.set_aspect("equal")
            ax.set_xlabel(f"Y [{unit}]", fontsize="small")
            ax.set_ylabel(f"X [{unit}], wound edge at the top", fontsize="small")
            # a dot about 0.7 a0 across; a thin grey rim keeps the cells that the map draws white visible
            px_per_unit = (w_px * 0.8) / (yhi - ylo)
            size = (0.7 * px_per_unit * 72 / dpi) ** 2
            dots = ax.scatter(
                y[0], x[0], c=values[0], s=size, cmap=cmap, vmin=lo, vmax=hi, marker="o",
                edgecolors="0.6" if cmap == "RdBu_r" else "none", linewidths=0.3,
            )  # fmt: skip
            fig.colorbar(dots, ax=ax, label=label(colour), shrink=0.8, extend=extend)
            quiver = None
            if arrows:
                quiver = ax.quiver(
                    y[0, sub], x[0, sub], vy[0, sub], vx[0, sub],
                    angles="xy", scale_units="xy", scale=scale, width=0.002, color="k", alpha=0.8,
                )  # fmt: skip
            title = ax.set_title("", fontsize="medium")

            def frame(k: int) -> None:
                dots.set_offsets(np.column_stack([y[k], x[k]]))
                dots.set_array(values[k])
                if quiver is not None:
                    quiver.set_offsets(np.column_stack([y[k, sub], x[k, sub]]))
                    quiver.set_UVC(vy[k, sub], vx[k, sub])
                title.set_text(f"t = {times[k]:g} t0   (frame {k + 1} of {len(keep)}, realization {realization})")

            # matplotlib's types say fps: int; both writers take any rate > 0 (Pillow: frames of
            # int(1000 / fps) ms; ffmpeg: -framerate str(fps)), and --fps is a float
            writer: animation.AbstractMovieWriter
            if out.suffix.lower() == ".gif":
                writer = animation.PillowWriter(fps=fps)  # type: ignore[arg-type]
            else:
                writer = animation.FFMpegWriter(
                    fps=fps,  # type: ignore[arg-type]
                    codec="libx264",
                    extra_args=["-pix_fmt", "yuv420p", "-f", "mp4"],
                )
            from ..progress import bar

            try:
                with atomic_write(out, keep_suffix=True) as tmp, writer.saving(fig, str(tmp), dpi):
                    with bar(f"movie {out.name}", enabled=progress, unit="frame") as report:
                        for k in range(len(keep)):
                            frame(k)
                            writer.grab_frame()
                            if report is not None:
                                report(k + 1, len(keep))
            finally:
                plt.close(fig)
        return out, len(keep)


def colour_scale(values: np.ndarray, quantity: str) -> tuple[float, float, str, str]:
    """(vmin, vmax, colormap, colour-bar extend) for a movie's values, the same in every frame.

    The 1st to 99th percentile; ``phi`` on [-1, 1]. A quantity of both signs, neither much
    smaller than the other (the smaller side at least a tenth), gets a diverging map symmetric
    about 0; otherwise viridis. ``extend`` says which ends of the bar are clipped.
    """
    finite = values[np.isfinite(values)]
    if not finite.size:
        return 0.0, 1.0, "viridis", "neither"
    lo, hi = (-1.0, 1.0) if quantity == "phi" else (float(v) for v in np.percentile(finite, [1, 99]))
    cmap = "viridis"
    if lo < 0 < hi and min(-lo, hi) >= 0.1 * max(-lo, hi):
        m = max(-lo, hi)
        lo, hi, cmap = -m, m, "RdBu_r"
    if hi <= lo:
        hi = lo + max(abs(lo), 1.0) * 1e-12
    below, above = bool((finite < lo).any()), bool((finite > hi).any())
    extend = {(True, True): "both", (True, False): "min", (False, True): "max"}.get((below, above), "neither")
    return lo, hi, cmap, extend
