"""The 3D scene of a run: the robot's bodies, their world poses per frame, the paths.

:func:`build_scene` makes a :class:`Scene` from a :class:`~mobman.sim.SimResult`: the
URDF's visual meshes when the robot was imported from a URDF that can be found
(:mod:`mobman.viz.urdf_scene`, needs ``mobman[viz]``), else shapes made from the robot
description (:func:`primitive_bodies`: a box for the base, discs for the wheels, a cylinder
per link, spheres at the joints). Every body's pose is computed here, in Python, for every
frame; the report's viewer (:mod:`mobman.viz.viewer`) only draws them. :meth:`Scene.payload`
is the scene as JSON-ready data, arrays as base64 of little-endian float32 and uint32.
"""

from __future__ import annotations

import base64
import logging
import math
from dataclasses import dataclass, field
from typing import Any, Callable, Mapping

import numpy as np

from mobman.sim.result import SimResult
from mobman.robots.shapes import primitive_layout
from mobman.robots.kinematics import axis_rotations, base_transforms, link_frames
from mobman.viz.bodies import Body, Geometry, Visual

__all__ = ["Geometry", "Visual", "Body", "Scene", "build_scene", "primitive_bodies", "base_transforms",
           "wheel_angles", "link_frames", "axis_rotations", "live_scene", "pose7", "DEFAULT_FPS",
           "DEFAULT_MAX_TRIANGLES"]

log = logging.getLogger(__name__)

#: Frames per second of simulated time in the scene.
DEFAULT_FPS = 30.0

#: Triangle budget of all meshes of a robot (TIAGo: about 2 MB in the report).
DEFAULT_MAX_TRIANGLES = 120_000

_BASE_COLOR = (0.93, 0.55, 0.18, 1.0)
_WHEEL_COLOR = (0.15, 0.15, 0.17, 1.0)
_MARK_COLOR = (0.95, 0.95, 0.95, 1.0)
_LINK_COLORS = ((0.25, 0.47, 0.85, 1.0), (0.85, 0.85, 0.88, 1.0))
_JOINT_COLOR = (0.3, 0.3, 0.33, 1.0)
_EE_COLOR = (0.84, 0.15, 0.16, 1.0)


# ------------------------------------------------------------------ data
@dataclass(eq=False)
class Scene:
    """What the 3D view shows.

    Attributes
    ----------
    robot : str
        Robot name.
    kind : str
        ``"meshes"`` (the URDF's visuals) or ``"shapes"`` (made from the robot description).
    note : str
        How the robot is drawn and why (a missing extra, a URDF not found, ...).
    bodies : list of Body
    t : (F,) ndarray
        Frame times.
    poses : (F, B, 4, 4) ndarray
        Each body's world pose at each frame.
    paths : dict of str to (N, 3) ndarray
        ``ee`` (the end effector's trace), ``ee_d`` (the reference; NaN where none),
        ``base`` (the axle midpoint), on the run's samples.
    path_t : (N,) ndarray
        The samples' times.
    obstacles : list of dict
        :meth:`mobman.model.obstacles.Obstacle.to_dict`: ``{"shape": "box"|"sphere"|"cylinder",
        "position": [x, y, z], "size": r or [...], "rpy": [...]}`` (the run's ``metadata["obstacles"]``).
    """

    robot: str
    kind: str
    note: str
    bodies: list[Body]
    t: np.ndarray
    poses: np.ndarray
    paths: dict[str, np.ndarray]
    path_t: np.ndarray
    obstacles: list[dict] = field(default_factory=list)

    @property
    def n_meshes(self) -> int:
        """Visuals in all (each one mesh in the viewer)."""
        return sum(len(b.visuals) for b in self.bodies)

    @property
    def mesh_triangles(self) -> int:
        """Triangles of the mesh visuals (the viewer adds the shapes')."""
        return sum(v.geometry.triangles for b in self.bodies for v in b.visuals)

    def payload(self) -> dict[str, Any]:
        """The scene as JSON-ready data (arrays as base64 strings, little-endian).

        Geometries are listed once and referenced by index (TIAGo's four casters share one
        mesh); poses are ``(F, B, 7)`` float32: position, then the quaternion x, y, z, w.
        """
        geoms: list[Geometry] = []
        index: dict[int, int] = {}

        def gid(g: Geometry) -> int:
            if id(g) not in index:
                index[id(g)] = len(geoms)
                geoms.append(g)
            return index[id(g)]

        bodies = [{"name": b.name, "visuals": [{"geometry": gid(v.geometry), "pose": pose7(v.pose).tolist(),
                                                 "color": [round(c, 4) for c in v.color]} for v in b.visuals]}
                  for b in self.bodies]
        poses = pose7(self.poses.reshape(-1, 4, 4)).reshape(len(self.t), len(self.bodies), 7)
        return {"format": 1, "robot": self.robot, "kind": self.kind, "note": self.note,
                "geometries": [_geometry_payload(g) for g in geoms], "bodies": bodies,
                "n_frames": int(len(self.t)), "t": _b64(self.t), "poses": _b64(poses),
                "path_t": _b64(self.path_t), "paths": {k: _b64(v) for k, v in self.paths.items()},
                "obstacles": self.obstacles}


def _b64(a: np.ndarray, dtype: str = "<f4") -> str:
    return base64.b64encode(np.ascontiguousarray(a, dtype=dtype).tobytes()).decode("ascii")


def _geometry_payload(g: Geometry) -> dict[str, Any]:
    if g.kind == "mesh":
        out = {"kind": "mesh", "label": g.label, "positions": _b64(g.vertices), "indices": _b64(g.faces, "<u4")}
        if g.normals is not None:     # int8, read as normalized (n * 127)
            out["normals"] = _b64(np.round(np.clip(g.normals, -1, 1) * 127), "i1")
        return out
    return {"kind": g.kind, "size": list(g.size)}


def pose7(t: np.ndarray) -> np.ndarray:
    """4x4 poses as position and unit quaternion, as the viewer reads them.

    Parameters
    ----------
    t : (..., 4, 4) ndarray

    Returns
    -------
    (..., 7) ndarray
        x, y, z, then the quaternion x, y, z, w.
    """
    t = np.asarray(t, dtype=float)
    r = t[..., :3, :3]
    w = np.sqrt(np.maximum(0.0, 1.0 + r[..., 0, 0] + r[..., 1, 1] + r[..., 2, 2])) / 2
    x = np.sqrt(np.maximum(0.0, 1.0 + r[..., 0, 0] - r[..., 1, 1] - r[..., 2, 2])) / 2
    y = np.sqrt(np.maximum(0.0, 1.0 - r[..., 0, 0] + r[..., 1, 1] - r[..., 2, 2])) / 2
    z = np.sqrt(np.maximum(0.0, 1.0 - r[..., 0, 0] - r[..., 1, 1] + r[..., 2, 2])) / 2
    x = np.copysign(x, r[..., 2, 1] - r[..., 1, 2])
    y = np.copysign(y, r[..., 0, 2] - r[..., 2, 0])
    z = np.copysign(z, r[..., 1, 0] - r[..., 0, 1])
    q = np.stack([x, y, z, w], axis=-1)
    q /= np.linalg.norm(q, axis=-1, keepdims=True)
    return np.concatenate([t[..., :3, 3], q], axis=-1)


def wheel_angles(result: SimResult, times: np.ndarray) -> np.ndarray:
    """Right and left wheel spin angles at ``times`` (rad, positive rolls forward), (F, 2).

    The wheel rates are the run's eta (``velocities = "wheels"``) or follow from its (v,
    omega) (``"vw"``): theta_R_dot = (v + D omega) / R, theta_L_dot = (v - D omega) / R;
    integrated by the trapezoid rule from 0 at the start.
    """
    meta = result.metadata or {}
    base = (meta.get("robot") or {}).get("base") or {}
    r, d = float(base.get("wheel_radius", 1.0)), float(base.get("half_track", 1.0))
    eta = np.asarray(result.eta, dtype=float)
    t = np.asarray(result.t, dtype=float)
    if len(t) == 0 or eta.ndim != 2 or eta.shape[1] < 2:
        return np.zeros((len(times), 2))
    if meta.get("velocities", "wheels") == "vw":
        rates = np.column_stack([(eta[:, 0] + d * eta[:, 1]) / r, (eta[:, 0] - d * eta[:, 1]) / r])
    else:
        rates = eta[:, :2]
    rates = np.where(np.isfinite(rates), rates, 0.0)
    dt = np.diff(t)[:, None]
    ang = np.vstack([np.zeros((1, 2)), np.cumsum(0.5 * dt * (rates[1:] + rates[:-1]), axis=0)])
    return np.column_stack([np.interp(times, t, ang[:, k]) for k in range(2)])


# ------------------------------------------------------------------ shapes
_ROLE_COLORS = {"base": _BASE_COLOR, "wheel": _WHEEL_COLOR, "mark": _MARK_COLOR, "joint": _JOINT_COLOR,
                "ee": _EE_COLOR}


def primitive_bodies(robot: Any, q: np.ndarray, wheels: np.ndarray) -> tuple[list[Body], np.ndarray]:
    """A robot without meshes drawn from its description, and the poses per frame.

    The shapes are :func:`mobman.robots.shapes.primitive_layout`'s (the collision model's too):
    the base is a box over the axle, the wheels are discs of radius R at +-D with a white
    mark that shows their spin, each link a cylinder from its joint to the next joint (or
    to the end effector), each joint a sphere (a box for a prismatic joint), the end
    effector a red sphere.

    Parameters
    ----------
    robot : RobotSpec
    q : (F, nq) ndarray
    wheels : (F, 2) ndarray
        Right and left wheel angles.

    Returns
    -------
    (list of Body, (F, B, 4, 4) ndarray)
    """
    tb = base_transforms(q)
    frames = link_frames(robot, q)
    n = len(q)
    bodies: list[Body] = []
    poses: list[np.ndarray] = []
    geoms = {"box": Geometry.box, "cylinder": Geometry.cylinder, "sphere": Geometry.sphere}
    for body in primitive_layout(robot):
        vis = tuple(Visual(geoms[s.kind](*((s.size,) if s.kind == "box" else s.size)), s.pose,
                           _ROLE_COLORS.get(s.role, _LINK_COLORS[max(body.carrier, 0) % len(_LINK_COLORS)]))
                    for s in body.shapes)
        bodies.append(Body(body.name, vis))
        t = (tb if body.carrier < 0 else frames[:, body.carrier]) @ body.offset[None]
        if body.spin is not None:
            spin = np.repeat(np.eye(4)[None], n, axis=0)
            spin[:, :3, :3] = axis_rotations((0.0, 1.0, 0.0), wheels[:, body.spin])
            t = t @ spin
        poses.append(t)
    return bodies, np.stack(poses, axis=1)


# ------------------------------------------------------------------ the scene
def build_scene(result: SimResult, *, urdf: Any = None, fps: float = DEFAULT_FPS,
                max_triangles: int = DEFAULT_MAX_TRIANGLES, meshes: bool = True) -> Scene:
    """The 3D scene of a run.

    Parameters
    ----------
    result : SimResult
        A run with its metadata (``metadata["robot"]``).
    urdf : str or Path, optional
        The robot's URDF, when it is not where its import found it (see
        :func:`mobman.viz.urdf_scene.find_urdf`).
    fps : float
        Frames per second of simulated time (positive); the run's samples are interpolated.
    max_triangles : int
        Triangle budget of the robot's meshes (at least 1,000).
    meshes : bool
        False: shapes from the robot description even for a URDF robot.

    Returns
    -------
    Scene

    Raises
    ------
    ValueError
        If the run has no robot in its metadata, no samples, or an argument is out of range.
    """
    from mobman.robots.spec import RobotSpec

    if not (isinstance(fps, (int, float)) and math.isfinite(fps) and fps > 0):
        raise ValueError(f"fps: expected a positive number, got {fps!r}")
    if not (isinstance(max_triangles, int) and max_triangles >= 1000):
        raise ValueError(f"max_triangles: expected an integer of at least 1000, got {max_triangles!r}")
    meta = result.metadata or {}
    if "robot" not in meta:
        raise ValueError("result: its metadata has no robot (was it written by mobman run?)")
    t = np.asarray(result.t, dtype=float)
    if len(t) == 0:
        raise ValueError("result: no samples")
    robot = RobotSpec.from_dict(meta["robot"])
    n_frames = max(2, int(round((t[-1] - t[0]) * fps)) + 1)
    times = np.linspace(t[0], t[-1], n_frames)
    q = np.column_stack([np.interp(times, t, col) for col in np.asarray(result.q, dtype=float).T])
    wheels = wheel_angles(result, times)
    kind, note, bodies, poses = "shapes", "", [], None
    if meshes:
        kind, note, bodies, poses = _mesh_bodies(meta["robot"], urdf, q, wheels, max_triangles)
    else:
        note = "shapes from the robot description (meshes turned off)"
    if poses is None:
        bodies, poses = primitive_bodies(robot, q, wheels)
        kind = "shapes"
    paths = {"ee": np.asarray(result.ee, dtype=float), "ee_d": np.asarray(result.ee_d, dtype=float),
             "base": np.column_stack([result.q[:, 0], result.q[:, 1], np.zeros(len(t))])}
    obstacles = [o for o in (meta.get("obstacles") or []) if isinstance(o, Mapping)]
    return Scene(robot=robot.name, kind=kind, note=note, bodies=bodies, t=times, poses=poses, paths=paths,
                 path_t=t, obstacles=[dict(o) for o in obstacles])


def live_scene(metadata: Mapping[str, Any], q0: np.ndarray, *, ref_t: np.ndarray, ref_ee: np.ndarray,
               urdf: Any = None, max_triangles: int = DEFAULT_MAX_TRIANGLES, meshes: bool = True
               ) -> tuple[Scene, Callable[[np.ndarray, np.ndarray], np.ndarray]]:
    """The 3D scene of a run before it runs, and how to pose the robot at its samples.

    What ``mobman run --view`` serves while the run computes: the robot at its initial
    configuration (the URDF's meshes or the shapes of :func:`primitive_bodies`, as
    :func:`build_scene` chooses), the reference path and the obstacles; no end-effector or
    base path yet (the page draws them from the streamed samples).

    Parameters
    ----------
    metadata : mapping
        The run's metadata as :func:`mobman.runner.run_scenario` writes it (``robot``, and
        ``obstacles`` if any).
    q0 : (nq,) ndarray
        The initial configuration.
    ref_t, ref_ee : (N,) and (N, 3) ndarray
        The reference's times and end-effector points (NaN where it prescribes none).
    urdf : str or Path, optional
        The robot's URDF, when it is not where its import found it.
    max_triangles : int
        Triangle budget of the robot's meshes (at least 1,000).
    meshes : bool
        False: shapes from the robot description even for a URDF robot.

    Returns
    -------
    (Scene, callable)
        The scene (two frames at t = 0), and ``poses(q (F, nq), wheels (F, 2)) -> (F, B, 7)``:
        the scene's bodies at those configurations and wheel angles, as :func:`pose7` gives them.

    Raises
    ------
    ValueError
        If the metadata has no robot, or an argument is out of range.
    """
    from mobman.robots.spec import RobotSpec

    if not (isinstance(max_triangles, int) and max_triangles >= 1000):
        raise ValueError(f"max_triangles: expected an integer of at least 1000, got {max_triangles!r}")
    if "robot" not in metadata:
        raise ValueError("metadata: no robot (expected run_scenario's metadata)")
    robot = RobotSpec.from_dict(metadata["robot"])
    q = np.repeat(np.asarray(q0, dtype=float)[None], 2, axis=0)
    wheels = np.zeros((2, 2))
    kind, note, bodies, poses = "shapes", "shapes from the robot description (meshes turned off)", [], None
    poser: Callable[[np.ndarray, np.ndarray], np.ndarray] | None = None
    if meshes:
        kind, note, bodies, poses = _mesh_bodies(metadata["robot"], urdf, q, wheels, max_triangles)
        if poses is not None:
            from mobman.robots.urdf_origin import find_urdf, urdf_poser

            _, world = urdf_poser(find_urdf(metadata["robot"], urdf)[0], metadata["robot"])
            names = [b.name for b in bodies]

            def poser(qs: np.ndarray, ws: np.ndarray) -> np.ndarray:
                w = world(qs, ws)
                return pose7(np.stack([w[n] for n in names], axis=1))
    if poses is None:
        bodies, poses = primitive_bodies(robot, q, wheels)
        kind = "shapes"

        def poser(qs: np.ndarray, ws: np.ndarray) -> np.ndarray:
            return pose7(primitive_bodies(robot, np.atleast_2d(qs), np.atleast_2d(ws))[1])
    obstacles = [dict(o) for o in (metadata.get("obstacles") or []) if isinstance(o, Mapping)]
    scene = Scene(robot=robot.name, kind=kind, note=note, bodies=bodies, t=np.zeros(2), poses=poses,
                  paths={"ee_d": np.asarray(ref_ee, dtype=float).reshape(-1, 3)},
                  path_t=np.asarray(ref_t, dtype=float), obstacles=obstacles)
    return scene, poser


def _mesh_bodies(robot: Mapping[str, Any], urdf: Any, q: np.ndarray, wheels: np.ndarray,
                 max_triangles: int) -> tuple[str, str, list[Body], np.ndarray | None]:
    from mobman.viz.urdf_scene import find_urdf, urdf_bodies

    origin, note = find_urdf(robot, urdf)
    if origin is None:
        return "shapes", f"shapes from the robot description: {note}", [], None
    try:
        bodies, poses, problems = urdf_bodies(origin, robot, q, wheels, max_triangles=max_triangles)
    except ImportError as exc:
        return "shapes", (f"shapes from the robot description: the URDF's meshes need trimesh and "
                          f"fast-simplification (pip install \"mobman[viz]\"; {exc})"), [], None
    except (ValueError, OSError) as exc:
        log.warning("3D view: %s", exc)
        return "shapes", f"shapes from the robot description: {str(exc)[:300]}", [], None
    if not bodies:
        return "shapes", f"shapes from the robot description: {origin.path.name} has no visuals", [], None
    if problems:
        note += "; not drawn: " + "; ".join(problems[:5]) + (f" (and {len(problems) - 5} more)"
                                                            if len(problems) > 5 else "")
    return "meshes", note, bodies, poses
