"""The 3D view as HTML: the report's first section, and the page ``mobman view`` serves.

:func:`viewer_section` embeds a :class:`~mobman.viz.scene.Scene` (as JSON in a
``<script type="application/json">``), three.js (``web/three.min.js``: three 0.160.1 and its
OrbitControls, MIT, bundled by ``scripts/build_three_bundle.sh``) and the viewer
(``web/viewer.js``) inline, so the page needs no network and no server. The view sits in
``#viewer`` and the page exposes ``window.mobman.viewer`` (``ready``, ``setTime(seconds)``,
``stats()``; see ``web/viewer.js``).
"""

from __future__ import annotations

import html
import json
from functools import lru_cache
from importlib import resources

from mobman.viz.scene import Scene

__all__ = ["viewer_section", "viewer_page", "VIEWER_CSS", "THREE_VERSION"]

#: The three.js release bundled.
THREE_VERSION = "0.160.1"

VIEWER_CSS = """
#viewer { background: #fff; border: 1px solid #d6d8dc; padding: 6px; margin: 0.6em 0 0.4em; }
#viewer .viewer-canvas { width: 100%; line-height: 0; }
#viewer canvas { display: block; width: 100%; touch-action: none; cursor: grab; }
#viewer .viewer-bar { display: flex; align-items: center; gap: 10px; padding: 6px 2px 0; font-size: 0.9em; }
#viewer .viewer-time { flex: 1; }
#viewer button, #viewer select { font: inherit; padding: 2px 10px; }
#viewer .viewer-clock { font-variant-numeric: tabular-nums; min-width: 12em; text-align: right; }
.plot-wrap { position: relative; line-height: 0; }
.plot-cursor { position: absolute; width: 0; border-left: 1.5px solid rgba(230, 120, 20, 0.9); display: none;
               pointer-events: none; }
.viewer-legend span { display: inline-block; margin-right: 1.2em; }
.viewer-legend i { display: inline-block; width: 1.6em; height: 0; vertical-align: middle; margin-right: 0.3em;
                   border-top: 2px solid; }
"""


@lru_cache(maxsize=None)
def _asset(name: str) -> str:
    text = (resources.files("mobman.viz") / "web" / name).read_text(encoding="utf-8")
    if "</script" in text.lower():
        raise ValueError(f"web/{name}: contains </script, which would end the inline script")
    return text


def _scene_json(scene: Scene, live: dict | None = None) -> str:
    # "<" escaped so that no text of the scene (a link name) can end the script element
    payload = scene.payload() if live is None else {**scene.payload(), "live": live}
    return json.dumps(payload, separators=(",", ":"), allow_nan=False).replace("<", "\\u003c")


def viewer_section(scene: Scene, *, heading: str = "3D view", live: dict | None = None) -> str:
    """The 3D view of ``scene`` as an HTML fragment with its scripts inline.

    Parameters
    ----------
    scene : Scene
        What to draw (:func:`mobman.viz.scene.build_scene`).
    heading : str
        The section's heading.
    live : dict, optional
        ``{"events": URL, "t_final": s}``: the view follows a run as it computes
        (``mobman run --view``, :mod:`mobman.viz.live`).

    Returns
    -------
    str
        The fragment: a heading, a note on how the robot is drawn, ``<div id="viewer">``
        with the canvas and the timeline (play, pause, speed, scrubber), the scene's JSON,
        three.js and the viewer script.
    """
    e = lambda x: html.escape(str(x), quote=True)  # noqa: E731
    how = ("the URDF's visual meshes" if scene.kind == "meshes" else "shapes from the robot description")
    note = f" ({e(scene.note)})" if scene.note else ""
    if live is not None:
        note += ("; <b class=\"viewer-live\">live</b>: the robot follows the run as it computes, and the page "
                 "becomes the run's report when it ends")
    return (f'<h2 id="view3d">{e(heading)}</h2>\n'
            f"<p class=\"sub\">{e(scene.robot)}, drawn from {how}{note}. Drag to orbit, right-drag or "
            "shift-drag to pan, wheel to zoom; move the pointer over a time plot below to move the robot there.</p>\n"
            '<p class="sub viewer-legend"><span><i style="border-color:#1f77b4"></i>end-effector trace</span>'
            '<span><i style="border-color:#d62728"></i>reference</span>'
            '<span><i style="border-color:#2ca02c"></i>base path</span></p>\n'
            '<div id="viewer"><div class="viewer-canvas"></div>\n<div class="viewer-bar">'
            '<button type="button" class="viewer-play">Play</button>'
            '<label>speed <select class="viewer-speed"><option value="0.25">0.25x</option>'
            '<option value="0.5">0.5x</option><option value="1" selected>1x</option><option value="2">2x</option>'
            '<option value="4">4x</option></select></label>'
            '<input type="range" class="viewer-time" aria-label="time">'
            '<span class="viewer-clock"></span>'
            '<button type="button" class="viewer-home">Reset view</button></div></div>\n'
            f'<script type="application/json" id="mobman-scene">{_scene_json(scene, live)}</script>\n'
            f"<script>{_asset('three.min.js')}</script>\n<script>{_asset('viewer.js')}</script>\n")


def viewer_page(scene: Scene, *, title: str | None = None, live: dict | None = None) -> str:
    """The 3D view alone as one HTML page (what :mod:`mobman.viz.animate3d` films).

    Parameters
    ----------
    scene : Scene
        What to draw.
    title : str, optional
        The page's title (default: the robot's name).
    live : dict, optional
        As :func:`viewer_section` takes it.

    Returns
    -------
    str
        A complete HTML document with the scripts inline.
    """
    t = html.escape(title or f"mobman 3D view: {scene.robot}", quote=True)
    return ("<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n"
            f"<title>{t}</title>\n<style>body {{ font-family: sans-serif; margin: 0 8px; background: #fafafa; }}"
            f"{VIEWER_CSS}</style>\n</head>\n<body>\n{viewer_section(scene, live=live)}</body>\n</html>\n")
