"""Animation of one flight, top-down or from the side: a GIF (always) and an MP4 beside it with ffmpeg.

The scene is the static view (obstacles, safe radii, reference) with the flown path growing and moving
obstacles moving. The dashed safe outline already holds the vehicle's radius, so the vehicle is drawn as
its centre point (red while in contact): the point touches a dashed outline exactly when the vehicle's
sphere touches the obstacle. Playback is real time by default (``speed`` 1): frames evenly spaced in
flight time at ``fps``; a flight longer than ``max_frames / fps`` seconds of playback is sped up to fit,
and every frame shows the speed it plays at. The side view is the plots' along-track vs height plane
(reporting/side.py). ``ffmpeg_available()`` says whether an MP4 will be written.
"""

from __future__ import annotations

import subprocess
from pathlib import Path

import numpy as np
from matplotlib import animation
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from PIL import Image

from quadcbf.atomic_files import atomic_path
from quadcbf.errors import OutputError
from quadcbf.reporting.clock_line import ClockLine
from quadcbf.reporting.scene import (
    FLOWN_STYLE,
    LEGEND,
    REFERENCE_STYLE,
    draw_obstacles,
    legend_handles_xy,
    scene_extent_m,
    top_outline,
    top_project,
)
from quadcbf.reporting.series import FlightSeries, flight_series
from quadcbf.reporting.shapes import footprint_xy, is_moving
from quadcbf.reporting.side import side_frame, side_limits, silhouette
from quadcbf.simulation.log import FlightLog

WIDTH_IN, DPI = 6.0, 80            # 480 px wide; the height follows the scene, in even pixels (H.264)
VEHICLE_COLOR, CONTACT_COLOR = "tab:blue", "red"
VIEWS = ("top", "side")
LEGEND_IN = 0.55                   # room under the axes for the legend (inches)


def _scene_limits(s: FlightSeries) -> tuple[tuple[float, float], tuple[float, float]]:
    """Fixed XY limits covering the paths and every obstacle at the start and at the end."""
    extent = scene_extent_m(s)
    pts = [s.position_m[:, :2], s.reference_m[:, :2]]
    for ob in s.obstacles:
        for t in (s.t_start_s, s.t_end_s):
            pts.append(footprint_xy(ob, ob.center_at(t), s.vehicle_radius_m, extent))
    allpts = np.vstack(pts)
    lo, hi = allpts.min(axis=0), allpts.max(axis=0)
    pad = 0.05 * float(np.max(hi - lo)) + s.vehicle_radius_m
    return (lo[0] - pad, hi[0] + pad), (lo[1] - pad, hi[1] + pad)


def _figure_size(xlim: tuple[float, float], ylim: tuple[float, float]) -> tuple[float, float]:
    """Figure size whose axes fit the scene's aspect, 3 to 7 inches high, both sides an even pixel count."""
    aspect = (ylim[1] - ylim[0]) / (xlim[1] - xlim[0])
    height = float(np.clip(WIDTH_IN * 0.84 * aspect + 0.8, 3.0, 7.0)) + LEGEND_IN
    return WIDTH_IN, 2 * round(height * DPI / 2) / DPI


class GifWriter(animation.PillowWriter):
    """PillowWriter that takes the canvas as already drawn (blitted) and maps it to one shared palette.

    The stock ``grab_frame`` redraws the whole figure and ``Animation.save`` draws it again, about ten
    times the cost of blitting a few artists; one palette for all frames also lets the GIF store
    only the changed region of each frame.
    """

    def __init__(self, fps: int, palette: Image.Image) -> None:
        super().__init__(fps=fps)
        self.palette = palette

    def grab_frame(self, **savefig_kwargs) -> None:
        rgb = Image.fromarray(np.asarray(self.fig.canvas.buffer_rgba())).convert("RGB")
        self._frames.append(rgb.quantize(palette=self.palette, dither=Image.Dither.NONE))


class Mp4Writer(animation.FFMpegWriter):
    """FFMpegWriter that pipes the canvas as already drawn (raw RGBA, the writer's frame format)."""

    def grab_frame(self, **savefig_kwargs) -> None:
        self._proc.stdin.write(np.asarray(self.fig.canvas.buffer_rgba()).tobytes())


def clock_parts(s: FlightSeries, playback: float) -> list[str | int]:
    """The frame's clock line (reporting/clock_line.py): the time and, with obstacles, the clearance, in fields
    as wide as the flight's widest value."""
    times = (s.t_start_s, s.t_end_s)
    parts: list[str | int] = ["t = ", max(len(f"{t:.2f}") for t in times), " s"]
    if s.obstacles:
        parts += ["   clearance ", max(len(f"{c:+.2f}") for c in (np.min(s.clearance_m), np.max(s.clearance_m))), " m"]
    return [*parts, f"   playback {playback:.2g}x real time"]


def frame_plan(s: FlightSeries, fps: int, max_frames: int, speed: float = 1.0) -> tuple[np.ndarray, float]:
    """(sample index of each frame, playback speed): frames evenly spaced in flight time, ``speed`` times
    real time at ``fps``, sped up further when that would take more than ``max_frames`` frames."""
    if not speed > 0:
        raise ValueError(f"speed must be > 0, got {speed}")
    duration = s.t_end_s - s.t_start_s
    n = int(np.clip(np.ceil(duration * fps / speed) + 1, 2, max(max_frames, 2)))
    times = np.linspace(s.t_start_s, s.t_end_s, n)
    idx = np.clip(np.searchsorted(s.time_s, times), 0, len(s.time_s) - 1)
    return idx, (duration / (n - 1)) * fps if duration > 0 else 1.0


class FlightAnimation:
    """The figure, its static background, and the few artists each frame redraws."""

    def __init__(self, s: FlightSeries, frames: np.ndarray, playback: float = 1.0, view: str = "top") -> None:
        if view not in VIEWS:
            raise ValueError(f"view must be one of {', '.join(VIEWS)}, not {view!r}")
        self.s, self.frames, self.playback = s, frames, playback
        self.extent = scene_extent_m(s)
        if view == "top":
            outline, project = top_outline(s), top_project
            xlim, ylim = _scene_limits(s)
            labels = ("x (m)", "y (m)")
        else:
            frame = side_frame(s)
            extent = self.extent

            def outline(ob, c, inflate):
                return silhouette(ob, c, inflate, extent, frame)

            project = frame.project
            xlim, ylim = side_limits(s, frame)
            labels = ("along-track distance (m)", "height z (m)")
        self.points = project(s.position_m)
        self.fig = Figure(figsize=_figure_size(xlim, ylim), dpi=DPI)
        self.canvas = FigureCanvasAgg(self.fig)
        ax = self.ax = self.fig.add_subplot()
        height = self.fig.get_figheight()
        self.fig.subplots_adjust(left=0.13, right=0.97, top=1 - 0.3 / height, bottom=(0.5 + LEGEND_IN) / height)
        ax.set_xlim(*xlim)
        ax.set_ylim(*ylim)
        ax.set_aspect("equal", adjustable="box")
        ax.set_xlabel(labels[0])
        ax.set_ylabel(labels[1])
        ax.set_title(s.heading("top-down" if view == "top" else "side view"), fontsize=10)
        ax.grid(True, color="0.9", linewidth=0.6)
        ref = project(s.reference_m)
        ax.plot(ref[:, 0], ref[:, 1], label="reference", **REFERENCE_STYLE)
        self.moving = [p for p in draw_obstacles(ax, s, outline, project, s.t_start_s) if is_moving(p.obstacle)]
        (self.path,) = ax.plot([], [], label="flown", **FLOWN_STYLE)
        (self.vehicle,) = ax.plot([self.points[0, 0]], [self.points[0, 1]], "o", markersize=5, zorder=4,
                                  color=VEHICLE_COLOR, markeredgecolor="black", markeredgewidth=0.6)
        handles = [*ax.get_legend_handles_labels()[0],
                   Line2D([], [], marker="o", linestyle="none", color=VEHICLE_COLOR, markeredgecolor="black",
                          label="vehicle centre (red: contact)"), *legend_handles_xy()]
        self.fig.legend(handles=handles, loc="lower center", bbox_to_anchor=(0.5, 0.005), ncol=3,
                        **(LEGEND | {"fontsize": 7}))
        self.clock = ClockLine(ax, 0.02, 0.97, clock_parts(s, playback))
        moving = [a for p in self.moving for a in (p.body, p.safe)]
        self.dynamic = [*moving, self.path, self.vehicle, *self.clock.fields]
        self.background = self._draw_background()

    def _draw_background(self):
        """Draw everything that never changes once, and keep the pixels."""
        for artist in self.dynamic:
            artist.set_visible(False)
        self.canvas.draw()
        for artist in self.dynamic:
            artist.set_visible(True)
        return self.canvas.copy_from_bbox(self.fig.bbox)

    def update(self, i: int) -> None:
        """Move the dynamic artists to frame i."""
        k = int(self.frames[i])
        s = self.s
        t = float(s.time_s[k])
        self.path.set_data(self.points[:k + 1, 0], self.points[:k + 1, 1])
        self.vehicle.set_data([self.points[k, 0]], [self.points[k, 1]])
        self.vehicle.set_color(CONTACT_COLOR if s.clearance_m[k] < 0 else VEHICLE_COLOR)
        self.vehicle.set_markeredgecolor("black")
        for patches in self.moving:
            patches.move_to(t)
        values = (f"{t:.2f}", f"{s.clearance_m[k]:+.2f}") if s.obstacles else (f"{t:.2f}",)
        self.clock.set(*values)

    def blit(self, i: int) -> None:
        """Frame i on the canvas: background pixels, then the dynamic artists over them."""
        self.update(i)
        self.canvas.restore_region(self.background)
        for artist in self.dynamic:
            self.ax.draw_artist(artist)

    def palette(self) -> Image.Image:
        """A 256-colour palette from the last frame with the vehicle in its contact colour."""
        self.blit(len(self.frames) - 1)
        self.vehicle.set_color(CONTACT_COLOR)
        self.ax.draw_artist(self.vehicle)
        rgb = Image.fromarray(np.asarray(self.canvas.buffer_rgba())).convert("RGB")
        return rgb.quantize(256, method=Image.Quantize.FASTOCTREE)

    def save(self, path: Path, writer: animation.AbstractMovieWriter) -> Path:
        """Write every frame to ``path`` atomically; OutputError if the writer (ffmpeg) fails.

        Not matplotlib's ``writer.saving``: it finishes the file even when a frame failed or Ctrl-C
        came, and the writer's own error (no frames yet) would then hide the real one."""
        try:
            with atomic_path(path) as tmp:
                writer.setup(self.fig, str(tmp), DPI)
                try:
                    for i in range(len(self.frames)):
                        self.blit(i)
                        writer.grab_frame()
                except BaseException:
                    _abandon(writer)
                    raise
                writer.finish()
        except subprocess.CalledProcessError as exc:  # ffmpeg ended with an error (a full disk, say)
            said = exc.stderr.decode(errors="replace") if isinstance(exc.stderr, bytes) else str(exc.stderr or "")
            last = said.strip().splitlines()[-1] if said.strip() else f"exit code {exc.returncode}"
            raise OutputError(path, f"the movie writer failed: {last}") from exc
        return path


def _abandon(writer: animation.AbstractMovieWriter) -> None:
    """Stop a writer whose movie will not be finished (an ffmpeg process is killed; frames are dropped)."""
    proc = getattr(writer, "_proc", None)
    if proc is not None and proc.poll() is None:
        proc.kill()
        proc.wait()


def ffmpeg_available() -> bool:
    """Whether matplotlib finds an ffmpeg to write MP4 files with."""
    return bool(animation.writers.is_available("ffmpeg"))


def _mp4_writer(fps: int) -> animation.AbstractMovieWriter | None:
    """An H.264 writer if ffmpeg is installed, else None (the MP4 is then skipped)."""
    if not ffmpeg_available():
        return None
    return Mp4Writer(fps=fps, codec="libx264", extra_args=["-pix_fmt", "yuv420p"])


def animate_flight(log: FlightLog | FlightSeries, out_path: str | Path, fps: int = 20, max_frames: int = 600,
                   speed: float = 1.0, view: str = "top", titles: str = "full") -> list[Path]:
    """Write ``out_path`` (a .gif) and, with ffmpeg, the same animation as .mp4 beside it; return the paths.

    ``speed``: playback against real time (1: real time, the default); ``view``: "top" or "side"."""
    s = log if isinstance(log, FlightSeries) else flight_series(log, max_points=max(max_frames, 2000), titles=titles)
    gif = Path(out_path).with_suffix(".gif")
    frames, playback = frame_plan(s, fps, max_frames, speed)
    movie = FlightAnimation(s, frames, playback, view)
    written = [movie.save(gif, GifWriter(fps, movie.palette()))]
    writer = _mp4_writer(fps)
    if writer is not None:
        written.append(movie.save(gif.with_suffix(".mp4"), writer))
    movie.fig.clear()
    return written
