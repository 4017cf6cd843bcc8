"""``mobman run --view``: the run's samples as it computes them, for the live 3D view.

A :class:`LiveFeed` is the run's ``progress`` (:func:`mobman.sim.simulate`): called with the
time it passes the time on (a progress bar's ``to``); its ``sample(t, x)``
(:mod:`mobman.sim.hooks`) keeps the configuration q of the latest output sample, at most one
per 1 % of the run's time or per 0.1 s of wall time, whichever comes first. Nothing else runs
on the run's thread: the bodies' poses, the wheel angles and the end effector of the kept
samples are computed when a page asks for them (:meth:`LiveFeed.frames`, on the server's
thread), in batches.

:func:`mobman.runner.run_scenario` calls :meth:`LiveFeed.begin` once the scenario is built,
before the run: it builds the scene of the run's start (:func:`mobman.viz.scene.live_scene`:
the robot's meshes or shapes, the reference path, the obstacles) and the page
(:func:`live_page`). :class:`mobman.viz.serve.ReportServer` serves that page and the samples
as Server-Sent Events (``/events``) until :meth:`LiveFeed.finish`; after it, the run's report,
as ``mobman view`` does.
"""

from __future__ import annotations

import base64
import math
import threading
import time
from typing import Any, Callable, Mapping

import numpy as np

__all__ = ["LiveFeed", "live_page"]


def _b64(a: np.ndarray) -> str:
    return base64.b64encode(np.ascontiguousarray(a, dtype="<f4").tobytes()).decode("ascii")


class LiveFeed:
    """The run's live samples, as the run's ``progress``.

    Parameters
    ----------
    progress : callable, optional
        Called with the time as the run advances (a progress bar's ``to``).
    on_begin : callable, optional
        ``on_begin(feed)`` once the scene is built, before the run (print the address, open
        a browser).
    fraction : float
        Keep a sample when the run's time advanced by this fraction of ``t_final`` since the
        last kept one (default 0.01), in (0, 1].
    wall : float
        ... or when this many wall-clock seconds passed since (default 0.1), > 0.
    urdf : str or Path, optional
        The robot's URDF, if it is not where its import found it.

    Raises
    ------
    ValueError
        ``fraction`` or ``wall`` out of range.
    """

    def __init__(self, *, progress: Callable[[float], Any] | None = None,
                 on_begin: Callable[["LiveFeed"], Any] | None = None, fraction: float = 0.01,
                 wall: float = 0.1, urdf: Any = None) -> None:
        if not (isinstance(fraction, (int, float)) and 0 < fraction <= 1):
            raise ValueError(f"fraction: expected a number in (0, 1], got {fraction!r}")
        if not (isinstance(wall, (int, float)) and math.isfinite(wall) and wall > 0):
            raise ValueError(f"wall: expected a positive number of seconds, got {wall!r}")
        if progress is not None and not callable(progress):
            raise ValueError(f"progress: expected a callable or None, got {type(progress).__name__}")
        self._progress, self._on_begin = progress, on_begin
        self._fraction, self._wall, self._urdf = float(fraction), float(wall), urdf
        self._cond = threading.Condition()
        self._convert = threading.Lock()
        self._raw: list[tuple[float, np.ndarray, np.ndarray]] = []   # (t, q, eta) kept by sample()
        self._t: list[float] = []                                   # the converted frames
        self._poses: list[np.ndarray] = []
        self._ee: list[np.ndarray] = []
        self._base: list[np.ndarray] = []
        self._wheels = np.zeros(2)
        self._prev_eta = np.zeros(0)
        self._page: bytes | None = None
        self._nq = self._ne = 0
        self._step = math.inf
        self._last_t, self._last_wall = -math.inf, -math.inf
        self.done = False
        self.error: str | None = None
        self.t_final = 0.0

    # ------------------------------------------------------------------ the run's side
    def begin(self, metadata: Mapping[str, Any], model: Any, reference: Any, q0: Any, t_final: float) -> None:
        """Build the scene and the page of the run's start; called before the run.

        Parameters
        ----------
        metadata : mapping
            The run's metadata (``robot``, ``velocities``, ``obstacles``).
        model : Model
            The robot's model (``nq``, ``n_eta``, ``ee_position(q)``).
        reference : Reference
            The run's reference (its end-effector path is drawn).
        q0 : array_like
            The initial configuration.
        t_final : float
            The run's final time, s (positive).

        Raises
        ------
        ValueError
            ``t_final`` not positive, or the metadata has no robot.
        """
        from mobman.viz.scene import live_scene

        t_final = float(t_final)
        if not (math.isfinite(t_final) and t_final > 0):
            raise ValueError(f"t_final: expected a positive number of seconds, got {t_final!r}")
        q0 = np.asarray(q0, dtype=float)
        ref_t = np.linspace(0.0, t_final, int(min(2001, max(2, round(t_final / 0.01) + 1))))
        ref_ee = np.full((ref_t.size, 3), np.nan)
        for k, t in enumerate(ref_t):
            try:
                ref_ee[k] = reference(float(t)).ee
            except Exception:   # noqa: BLE001 (a reference that cannot be sampled is not drawn)
                break
        scene, poser = live_scene(metadata, q0, ref_t=ref_t, ref_ee=ref_ee, urdf=self._urdf)
        base = (metadata.get("robot") or {}).get("base") or {}
        self._radius = float(base.get("wheel_radius", 1.0)) or 1.0
        self._track = float(base.get("half_track", 1.0))
        self._vw = metadata.get("velocities", "wheels") == "vw"
        self._poser, self._model = poser, model
        self._nq, self._ne = int(model.nq), int(model.n_eta)
        self.t_final = t_final
        self._step = self._fraction * t_final * (1 - 1e-9)
        self._page = live_page(scene, t_final=t_final).encode("utf-8")
        with self._cond:
            self._raw.append((0.0, q0.copy(), np.zeros(self._ne)))
            self._last_t, self._last_wall = 0.0, time.perf_counter()
            self._cond.notify_all()
        if self._on_begin is not None:
            self._on_begin(self)

    def __call__(self, t: float) -> None:
        """The run's progress: passed on to ``progress``.

        Parameters
        ----------
        t : float
            The simulated time reached, s.
        """
        if self._progress is not None:
            self._progress(t)

    def sample(self, t: float, x: np.ndarray) -> None:
        """Keep the configuration of the run's latest output sample (see the class).

        Parameters
        ----------
        t : float
            Its time, s.
        x : ndarray
            Its state [q, eta, z] (copied).
        """
        if t <= self._last_t:
            return
        now = time.perf_counter()
        if t - self._last_t < self._step and now - self._last_wall < self._wall:
            return
        q = np.array(x[:self._nq], dtype=float)
        eta = np.array(x[self._nq:self._nq + self._ne], dtype=float)
        with self._cond:
            self._raw.append((float(t), q, eta))
            self._last_t, self._last_wall = float(t), now
            self._cond.notify_all()

    def finish(self, error: str | None = None) -> None:
        """The run ended (and its folder is written): the page may load the report.

        Parameters
        ----------
        error : str, optional
            Why the run did not finish (the page says so).
        """
        with self._cond:
            self.done, self.error = True, error
            self._cond.notify_all()

    # ------------------------------------------------------------------ the server's side
    @property
    def started(self) -> bool:
        """True once :meth:`begin` built the page."""
        return self._page is not None

    def samples(self) -> int:
        """Samples kept so far (the initial configuration counts)."""
        with self._cond:
            return len(self._raw)

    def page(self) -> bytes | None:
        """The live page (None before :meth:`begin`)."""
        return self._page

    def wait(self, n: int, timeout: float) -> bool:
        """Wait until more than ``n`` samples were kept, or the run ended, or ``timeout`` s.

        Parameters
        ----------
        n : int
            Samples the caller has.
        timeout : float
            Seconds to wait at most.

        Returns
        -------
        bool
            True when there are more than ``n`` samples or the run ended.
        """
        with self._cond:
            return self._cond.wait_for(lambda: len(self._raw) > n or self.done, timeout)

    def frames(self, since: int) -> tuple[dict[str, Any] | None, int]:
        """The frames from index ``since`` on, as the page reads them.

        Parameters
        ----------
        since : int
            The first frame wanted (>= 0).

        Returns
        -------
        (dict or None, int)
            ``{"i0", "n", "t": [...], "poses": b64 float32 (n, B, 7), "ee": b64 (n, 3),
            "base": b64 (n, 3)}`` (None if there is none yet) and the index after the last.
        """
        self._catch_up()
        with self._convert:
            n = len(self._t)
            since = max(0, since)
            if since >= n:
                return None, since
            return ({"i0": since, "n": n - since, "t": [round(v, 6) for v in self._t[since:n]],
                     "poses": _b64(np.stack(self._poses[since:n])), "ee": _b64(np.stack(self._ee[since:n])),
                     "base": _b64(np.stack(self._base[since:n]))}, n)

    def _catch_up(self) -> None:
        """Pose the samples kept since the last call (on the caller's thread, in one batch)."""
        with self._convert:
            with self._cond:
                new = self._raw[len(self._t):]
            if not new:
                return
            t = np.array([s[0] for s in new])
            q = np.stack([s[1] for s in new])
            eta = np.stack([s[2] for s in new])
            wheels = np.empty((len(new), 2))
            prev_t, prev = (self._t[-1], self._rates(self._prev_eta)) if self._t else (t[0], self._rates(eta[0]))
            w = self._wheels.copy()
            for k in range(len(new)):      # the trapezoid rule on the kept samples: coarse, only drawn
                r = self._rates(eta[k])
                w = w + 0.5 * (t[k] - prev_t) * (r + prev)
                wheels[k], prev_t, prev = w, t[k], r
            self._wheels, self._prev_eta = w, eta[-1]
            poses = self._poser(q, wheels).astype(np.float32)
            for k in range(len(new)):
                try:
                    ee = np.asarray(self._model.ee_position(q[k]), dtype=float)
                except Exception:   # noqa: BLE001 (a state the model cannot place: no trace point)
                    ee = np.full(3, np.nan)
                self._t.append(float(t[k]))
                self._poses.append(poses[k])
                self._ee.append(ee)
                self._base.append(np.array([q[k, 0], q[k, 1], 0.0]))

    def _rates(self, eta: np.ndarray) -> np.ndarray:
        if eta.size < 2 or not np.all(np.isfinite(eta[:2])):
            return np.zeros(2)
        if self._vw:
            return np.array([(eta[0] + self._track * eta[1]) / self._radius,
                             (eta[0] - self._track * eta[1]) / self._radius])
        return np.asarray(eta[:2], dtype=float)


def live_page(scene: Any, *, t_final: float, events: str = "/events") -> str:
    """The 3D view of a run's start as one page that follows the run's samples.

    Parameters
    ----------
    scene : Scene
        :func:`mobman.viz.scene.live_scene`'s.
    t_final : float
        The run's final time, s (the timeline's end).
    events : str
        The address of the samples' Server-Sent Events.

    Returns
    -------
    str
        An HTML document: :func:`mobman.viz.viewer.viewer_page` with ``live`` in the scene;
        the viewer appends the streamed samples to its timeline, shows the latest while the
        run computes, and reloads the page (the run's report) when the run ends.
    """
    from mobman.viz.viewer import viewer_page

    return viewer_page(scene, title=f"mobman run (live): {scene.robot}",
                       live={"events": events, "t_final": float(t_final)})
