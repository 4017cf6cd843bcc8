"""Animation of a run: a top view and a 3D view, to GIF (Pillow) or MP4 (imageio-ffmpeg).

The top view shows the base footprint with its heading and wheels, the arm projected on
the ground (axle midpoint, joint origins and end effector from
:meth:`mobman.Model.joint_points`), the end-effector path so far against the reference
and the base path. The 3D view shows the arm, the footprint on the ground and the two
paths. Frames are drawn on one Agg figure whose artists are updated in place.

>>> animate(SimResult.load("out/case1"), "out/case1/animation.gif", fps=10)   # doctest: +SKIP
"""

from __future__ import annotations

import io
from pathlib import Path
from typing import Callable, Iterator

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from mpl_toolkits.mplot3d import Axes3D  # noqa: F401  (registers the "3d" projection)

from mobman.sim.result import SimResult

__all__ = ["animate", "animation_bytes", "frame_times", "render_frames", "model_of", "FORMATS"]

#: Output formats: name -> file suffix.
FORMATS = {"gif": ".gif", "mp4": ".mp4"}


def model_of(result: SimResult):
    """The :class:`~mobman.Model` of the robot a run recorded in its metadata."""
    from mobman.model import Model
    from mobman.robots.spec import RobotSpec

    meta = result.metadata or {}
    if "robot" not in meta:
        raise ValueError("result: its metadata has no robot (was it written by mobman run?)")
    return Model(RobotSpec.from_dict(meta["robot"]), velocities=meta.get("velocities", "wheels"))


def frame_times(result: SimResult, fps: float, speed: float = 1.0, max_frames: int | None = None) -> np.ndarray:
    """Indices into ``result.t`` of the frames: ``fps`` frames per second of video.

    ``speed`` seconds of simulated time pass per second of video; ``max_frames`` caps the
    count by raising the speed.
    """
    if not (np.isfinite(fps) and fps > 0):
        raise ValueError(f"fps: expected a positive number, got {fps}")
    if not (np.isfinite(speed) and speed > 0):
        raise ValueError(f"speed: expected a positive number, got {speed}")
    t = np.asarray(result.t, dtype=float)
    if t.size == 0:
        raise ValueError("result: no samples to animate")
    duration = t[-1] - t[0]
    n = int(np.floor(duration / speed * fps)) + 1
    if max_frames is not None and n > max_frames:
        n = max(int(max_frames), 2)
    wanted = np.linspace(t[0], t[-1], n) if n > 1 else t[:1]
    idx = np.clip(np.searchsorted(t, wanted - 1e-9), 0, t.size - 1)
    return np.unique(idx)


def _rot(theta: float) -> np.ndarray:
    c, s = np.cos(theta), np.sin(theta)
    return np.array([[c, -s], [s, c]])


class _Scene:
    """The figure and its artists; :meth:`draw` updates them for one sample."""

    def __init__(self, result: SimResult, model, *, dpi: int, size: tuple[float, float]) -> None:
        self.r = result
        self.model = model
        base = model.robot.base
        self.R, self.D = float(base.wheel_radius), float(base.half_track)
        # footprint: a box a little wider than the track, as long as the wheels (at least)
        self.half_len = max(1.3 * self.R, 0.6 * self.D)
        self.half_wid = 1.15 * self.D
        q = np.asarray(result.q, dtype=float)
        ee, ee_d = np.asarray(result.ee, float), np.asarray(result.ee_d, float)
        sample = np.linspace(0, len(q) - 1, min(len(q), 40)).astype(int)
        pts = np.concatenate([model.joint_points(q[k]) for k in sample])
        allxy = np.concatenate([q[:, :2], ee[:, :2], pts[:, :2]] +
                               ([ee_d[:, :2][np.isfinite(ee_d[:, :2]).all(axis=1)]]))
        pad = np.hypot(self.half_len, self.half_wid) + 0.1
        lo, hi = allxy.min(axis=0) - pad, allxy.max(axis=0) + pad
        zs = np.concatenate([pts[:, 2], ee[:, 2], ee_d[:, 2][np.isfinite(ee_d[:, 2])], [0.0]])
        self.lims = (lo, hi, (min(zs.min(), 0.0), max(zs.max(), 0.1) * 1.05))

        fig = Figure(figsize=size, dpi=dpi)
        FigureCanvasAgg(fig)
        self.fig = fig
        ax = fig.add_subplot(1, 2, 1)
        ax3 = fig.add_subplot(1, 2, 2, projection="3d")
        fig.subplots_adjust(left=0.07, right=0.98, bottom=0.1, top=0.88, wspace=0.12)
        self.ax, self.ax3 = ax, ax3

        # top view
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(lo[1], hi[1])
        ax.set_aspect("equal", adjustable="box")
        ax.grid(True, alpha=0.35)
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.set_title("top view", fontsize="medium")
        has_ref = np.isfinite(ee_d[:, :2]).all(axis=1).any()
        if has_ref:
            ax.plot(ee_d[:, 0], ee_d[:, 1], color="C3", lw=1.3, ls="--", label="EE reference", zorder=5)
        self.ee_path, = ax.plot([], [], color="C0", lw=1.8, label="EE path", zorder=6)
        self.base_path, = ax.plot([], [], color="C2", lw=1.4, label="base path", zorder=5)
        self.body, = ax.fill([], [], facecolor="0.8", edgecolor="0.25", lw=1.2, alpha=0.45, zorder=2,
                             label="base footprint")
        self.wheels = [ax.fill([], [], facecolor="0.15", edgecolor="0.15", alpha=0.8, zorder=3)[0] for _ in range(2)]
        self.heading = ax.annotate("", xy=(0, 0), xytext=(0, 0), zorder=7,
                                   arrowprops=dict(arrowstyle="-|>", color="C1", lw=2.0))
        self.arm, = ax.plot([], [], color="k", lw=2.2, marker="o", ms=4, zorder=8, label="arm (projection)")
        ax.plot([], [], color="C1", lw=2.0, label="heading")
        self.ee_dot, = ax.plot([], [], marker="o", ms=7, color="C0", ls="none", zorder=9)
        self.ref_dot, = ax.plot([], [], marker="x", ms=9, mew=2, color="C3", ls="none", zorder=9,
                                label="EE desired now" if has_ref else None)
        ax.legend(loc="upper left", fontsize="x-small", framealpha=0.8)

        # 3D view
        ax3.set_xlim(lo[0], hi[0])
        ax3.set_ylim(lo[1], hi[1])
        ax3.set_zlim(*self.lims[2])
        ax3.set_xlabel("x [m]")
        ax3.set_ylabel("y [m]")
        ax3.set_zlabel("z [m]")
        ax3.set_title("3D view", fontsize="medium")
        try:
            ax3.set_box_aspect((hi[0] - lo[0], hi[1] - lo[1], max(self.lims[2][1] - self.lims[2][0], 0.5)))
        except (AttributeError, ValueError):  # pragma: no cover - old matplotlib
            pass
        ref3 = np.isfinite(ee_d).all(axis=1)
        if ref3.any():
            ax3.plot(ee_d[ref3, 0], ee_d[ref3, 1], ee_d[ref3, 2], color="C3", lw=1.0, ls="--")
        self.ee3, = ax3.plot([], [], [], color="C0", lw=1.4)
        self.base3, = ax3.plot([], [], [], color="C2", lw=1.0)
        self.arm3, = ax3.plot([], [], [], color="k", lw=2.5, marker="o", ms=4)
        self.body3, = ax3.plot([], [], [], color="0.3", lw=1.2)
        self.wheels3 = [ax3.plot([], [], [], color="0.1", lw=3.0)[0] for _ in range(2)]
        self.title = fig.suptitle("", fontsize="medium")
        self.label = _label(result)

    def _box(self, center: np.ndarray, theta: float, half_len: float, half_wid: float) -> np.ndarray:
        corners = np.array([[half_len, half_wid], [-half_len, half_wid], [-half_len, -half_wid],
                            [half_len, -half_wid], [half_len, half_wid]])
        return center + corners @ _rot(theta).T

    def draw(self, k: int) -> np.ndarray:
        r = self.r
        q = np.asarray(r.q[k], dtype=float)
        xy, th = q[:2], float(q[2])
        rot = _rot(th)
        body = self._box(xy, th, self.half_len, self.half_wid)
        self.body.set_xy(body)
        wheel_xy = []
        for j, side in enumerate((-1.0, 1.0)):  # right, left
            c = xy + rot @ np.array([0.0, side * self.D])
            w = self._box(c, th, self.R, 0.12 * self.D)
            self.wheels[j].set_xy(w)
            wheel_xy.append((c + rot @ np.array([-self.R, 0.0]), c + rot @ np.array([self.R, 0.0])))
        tip = xy + rot @ np.array([self.half_len + 0.35 * self.half_wid, 0.0])
        self.heading.xy = tuple(tip)
        self.heading.set_position(tuple(xy))
        pts = self.model.joint_points(q)
        self.arm.set_data(pts[:, 0], pts[:, 1])
        ee = np.asarray(r.ee, dtype=float)
        self.ee_path.set_data(ee[:k + 1, 0], ee[:k + 1, 1])
        self.base_path.set_data(r.q[:k + 1, 0], r.q[:k + 1, 1])
        self.ee_dot.set_data([ee[k, 0]], [ee[k, 1]])
        ed = np.asarray(r.ee_d[k], dtype=float)
        if np.isfinite(ed[:2]).all():
            self.ref_dot.set_data([ed[0]], [ed[1]])
        # 3D
        self.arm3.set_data_3d(pts[:, 0], pts[:, 1], pts[:, 2])
        self.ee3.set_data_3d(ee[:k + 1, 0], ee[:k + 1, 1], ee[:k + 1, 2])
        self.body3.set_data_3d(body[:, 0], body[:, 1], np.zeros(len(body)))
        self.base3.set_data_3d(r.q[:k + 1, 0], r.q[:k + 1, 1], np.zeros(k + 1))
        for line, (a, b) in zip(self.wheels3, wheel_xy):
            line.set_data_3d([a[0], b[0]], [a[1], b[1]], [self.R, self.R])
        err = np.linalg.norm(np.where(np.isfinite(ed), ee[k] - ed, 0.0))
        extra = f", |EE error| = {err:.3g} m" if np.isfinite(ed).any() else ""
        self.title.set_text(f"{self.label}t = {r.t[k]:.2f} s{extra}")
        canvas = self.fig.canvas
        canvas.draw()
        return np.asarray(canvas.buffer_rgba())[..., :3].copy()


def _label(result: SimResult) -> str:
    meta = result.metadata or {}
    parts = [str(meta.get("scenario", "")).strip()]
    ctrl = meta.get("controller")
    if isinstance(ctrl, dict) and ctrl.get("kind"):
        parts.append(str(ctrl["kind"]))
    parts = [p for p in parts if p]
    return (" / ".join(parts) + ": ") if parts else ""


def render_frames(result: SimResult, indices: np.ndarray, *, model=None, dpi: int = 80,
                  size: tuple[float, float] = (10.0, 5.0)) -> Iterator[np.ndarray]:
    """RGB frames (H, W, 3) uint8 for the samples ``indices`` of ``result``."""
    scene = _Scene(result, model if model is not None else model_of(result), dpi=dpi, size=size)
    try:
        for k in indices:
            yield scene.draw(int(k))
    finally:
        scene.fig.clear()


def _write_gif(frames: list[np.ndarray], fps: float) -> bytes:
    from PIL import Image

    # one palette for all frames, from the last frame (everything is drawn by then)
    palette = Image.fromarray(frames[-1]).quantize(colors=128, method=Image.Quantize.MEDIANCUT)
    images = [Image.fromarray(f).quantize(palette=palette, dither=Image.Dither.NONE) for f in frames]
    buf = io.BytesIO()
    images[0].save(buf, format="GIF", save_all=True, append_images=images[1:], loop=0,
                   duration=max(20, int(round(1000.0 / fps))), optimize=False, disposal=1)
    return buf.getvalue()


def _write_mp4(path: Path, frames: Iterator[np.ndarray], fps: float, on_frame: Callable[[], None]) -> None:
    import imageio_ffmpeg

    writer = None
    tmp = path.with_name(f".{path.name}.tmp.mp4")
    try:
        for frame in frames:
            if writer is None:
                h, w = frame.shape[:2]
                writer = imageio_ffmpeg.write_frames(str(tmp), (w, h), fps=fps, codec="libx264",
                                                     pix_fmt_in="rgb24", pix_fmt_out="yuv420p",
                                                     macro_block_size=16, quality=7,
                                                     ffmpeg_log_level="error")
                writer.send(None)
            writer.send(np.ascontiguousarray(frame))
            on_frame()
        if writer is not None:
            writer.close()
            writer = None
        tmp.replace(path)
    finally:
        if writer is not None:
            writer.close()
        if tmp.exists():
            tmp.unlink()


def animation_bytes(result: SimResult, *, fps: float = 10.0, speed: float = 1.0, max_frames: int | None = 150,
                    dpi: int = 60, model=None, quiet: bool = True) -> bytes:
    """A GIF of the run in memory (for embedding, e.g. in the report)."""
    from mobman.progress import progress_bar

    idx = frame_times(result, fps, speed, max_frames)
    with progress_bar(len(idx), "animation", unit="frames", quiet=quiet) as bar:
        frames = []
        for f in render_frames(result, idx, model=model, dpi=dpi):
            frames.append(f)
            bar.update()
    return _write_gif(frames, fps)


def animate(result: SimResult, path: str | Path, *, fmt: str | None = None, fps: float = 20.0,
            speed: float = 1.0, dpi: int = 80, max_frames: int | None = None, model=None,
            quiet: bool = False) -> Path:
    """Write an animation of ``result`` to ``path``.

    Parameters
    ----------
    result : SimResult
    path : str or Path
        Output file; its suffix gives the format unless ``fmt`` is given.
    fmt : {"gif", "mp4"}, optional
    fps : float
        Frames per second of video.
    speed : float
        Simulated seconds per second of video (1: real time).
    dpi : int
        Resolution; the frame is 10 x 5 inches (800 x 400 pixels at 80 dpi).
    max_frames : int, optional
        Cap on the number of frames (the playback is then faster than ``speed``).
    model : Model, optional
        The robot's model (default: built from the result's metadata).
    quiet : bool
        No progress bar (there is none either when stderr is not a terminal).

    Returns
    -------
    Path
    """
    from mobman._io import atomic_write_bytes
    from mobman.progress import progress_bar

    path = Path(path)
    fmt = (fmt or path.suffix.lstrip(".")).lower()
    if fmt not in FORMATS:
        raise ValueError(f"format: expected one of {', '.join(FORMATS)}, got {fmt!r}")
    if not (isinstance(dpi, int) and 20 <= dpi <= 400):
        raise ValueError(f"dpi: expected an integer in [20, 400], got {dpi}")
    idx = frame_times(result, fps, speed, max_frames)
    model = model if model is not None else model_of(result)
    path.parent.mkdir(parents=True, exist_ok=True)
    with progress_bar(len(idx), f"animate {path.name}", unit="frames", quiet=quiet) as bar:
        frames = render_frames(result, idx, model=model, dpi=dpi)
        if fmt == "gif":
            collected = []
            for f in frames:
                collected.append(f)
                bar.update()
            atomic_write_bytes(path, _write_gif(collected, fps))
        else:
            _write_mp4(path, frames, fps, bar.update)
    return path
