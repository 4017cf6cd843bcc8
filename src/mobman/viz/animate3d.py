"""Animations (GIF, MP4) filmed from the report's 3D view, headless.

:func:`animate_3d` builds the run's :class:`~mobman.viz.scene.Scene` (the URDF's meshes,
or shapes from the robot description), opens the 3D view alone
(:func:`mobman.viz.viewer.viewer_page`) in headless Chromium with software GL
(:class:`mobman.viz.browser.HeadlessPage`; SwiftShader, no GPU), and for each frame calls
``window.mobman.viewer.setTime(t)`` and reads the canvas. The frames are written as a GIF
(Pillow) or an MP4 (H.264, the ffmpeg inside imageio-ffmpeg), the same writers as the 2D
animation (:mod:`mobman.viz.animate`). So the video shows what the report shows.

>>> animate_3d(SimResult.load("out/tiago-reach"), "out/tiago-reach/anim3d.mp4")   # doctest: +SKIP
"""

from __future__ import annotations

import base64
import io
import tempfile
from pathlib import Path
from typing import Iterator

import numpy as np

from mobman.sim.result import SimResult
from mobman.viz.animate import FORMATS, _write_gif, _write_mp4, frame_times
from mobman.viz.scene import DEFAULT_MAX_TRIANGLES, build_scene
from mobman.viz.viewer import viewer_page

__all__ = ["animate_3d", "can_animate_3d"]

_FRAME = ("(function () { var v = window.mobman.viewer; v.setTime(%r);"
          " return document.querySelector('#viewer canvas').toDataURL('image/png'); })()")


def can_animate_3d() -> bool:
    """True when a headless Chromium is on PATH (what :func:`animate_3d` needs)."""
    from mobman.viz.browser import find_chromium

    return find_chromium() is not None


def _frames(page, times: np.ndarray, on_frame) -> Iterator[np.ndarray]:
    from PIL import Image

    for t in times:
        url = page.evaluate(_FRAME % float(t))
        data = base64.b64decode(url.split(",", 1)[1])
        yield np.asarray(Image.open(io.BytesIO(data)).convert("RGB"))
        on_frame()


def animate_3d(result: SimResult, path: str | Path, *, fmt: str | None = None, fps: float = 20.0,
               speed: float = 1.0, size: tuple[int, int] = (1024, 576), max_frames: int | None = None,
               urdf: str | Path | None = None, max_triangles: int = DEFAULT_MAX_TRIANGLES,
               quiet: bool = False) -> Path:
    """Write an animation of ``result`` filmed from its 3D view.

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
    size : (int, int)
        Width and height of the frames in pixels (even numbers, 64 to 3840; MP4 rounds them up
        to multiples of 16).
    max_frames : int, optional
        Cap on the number of frames (the playback is then faster than ``speed``).
    urdf : str or Path, optional
        The robot's URDF, if it is not where its import found it.
    max_triangles : int
        Triangle budget of the robot's meshes.
    quiet : bool
        No progress bar.

    Returns
    -------
    Path

    Raises
    ------
    ValueError
        A format, size or rate out of range, or a run the 3D view cannot show.
    mobman.viz.browser.BrowserError
        No chromium, or it failed.
    """
    from mobman._io import atomic_write_bytes
    from mobman.progress import progress_bar
    from mobman.viz.browser import HeadlessPage

    path = Path(path)
    fmt = (fmt or path.suffix.lstrip(".")).lower()
    if fmt not in FORMATS:
        raise ValueError(f"format: expected one of {', '.join(FORMATS)}, got {fmt!r}")
    w, h = (size if isinstance(size, (tuple, list)) and len(size) == 2 else (None, None))
    if not all(isinstance(v, int) and 64 <= v <= 3840 and v % 2 == 0 for v in (w, h)):
        raise ValueError(f"size: expected two even integers in [64, 3840], got {size!r}")
    idx = frame_times(result, fps, speed, max_frames)
    times = np.asarray(result.t, dtype=float)[idx]
    span = float(times[-1] - times[0]) if len(times) > 1 else 0.0
    scene_fps = max(1.0, (len(times) - 1) / span) if span > 0 else 1.0
    scene = build_scene(result, urdf=urdf, fps=min(scene_fps, 120.0), max_triangles=max_triangles)
    path.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="mobman-anim3d-") as tmp:
        page_file = Path(tmp) / "view.html"
        page_file.write_text(viewer_page(scene), encoding="utf-8")
        with HeadlessPage(width=max(w + 40, 400), height=max(h + 200, 300), timeout=60.0) as page, \
                progress_bar(len(times), f"animate {path.name} (3D)", unit="frames", quiet=quiet) as bar:
            page.goto(page_file)
            page.evaluate("window.mobman.viewer.ready")
            page.evaluate(f"window.mobman.viewer.setSize({w}, {h})")
            frames = _frames(page, times, bar.update)
            if fmt == "gif":
                atomic_write_bytes(path, _write_gif(list(frames), fps))
            else:
                _write_mp4(path, frames, fps, lambda: None)
            if page.errors:
                raise ValueError(f"3D view: {page.errors[0][:200]}")
    return path
