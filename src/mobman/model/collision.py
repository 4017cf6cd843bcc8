"""Distances between the robot and obstacles (and between its own links), with their gradients.

This is the API a controller builds velocity-damper rows on (kept stable)::

    cm = CollisionModel.build(robot_spec, model, obstacles)       # once
    dist = cm.evaluate(q, influence=0.3)                          # every control step
    # for each pair i closer than the influence distance d_i:
    #     dist.J[i] @ H(q) @ eta >= -xi * (dist.d[i] - d_s) / (d_i - d_s)

:meth:`CollisionModel.evaluate` returns a :class:`Distances`: for every pair of shapes whose
distance is below ``influence``, ``d`` (coal's signed distance, m: negative when the shapes
penetrate), ``J`` = dd/dq (nq columns, q = [x, y, theta, q_1..q_n]), ``kind`` (the
obstacle's index, -1 for a self pair) and ``names``. ``J`` is analytic: with p1 on shape 1
and p2 on shape 2 the witness points coal returns and n the unit normal from shape 1 to
shape 2, d = n . (p2 - p1), and

    dd/dq = n^T (J_p2 - J_p1)

where J_p is the Jacobian of the point p held fixed on its shape's carrier (zero for an
obstacle, which does not move): the base's columns [e_x, e_y, e_z x (p - b)] (b the axle
midpoint on the ground), and for each joint i at or below the carrier, a_i x (p - o_i) for a
revolute joint and a_i for a prismatic one (a_i the joint's world axis, o_i its origin).
Robot shapes are always shape 1. ``tests/test_collision.py`` checks ``J`` against central
differences of ``d``.

The robot's shapes are :func:`mobman.model.collision_geometry.robot_geometry`'s (a URDF's
``<collision>`` elements, meshes as convex hulls; or the description's primitive shapes).
Self pairs: two shapes on different carriers, the carriers not parent and child (base and
link 0, link i and link i + 1), and not in contact (d <= 0) at
:func:`~mobman.model.collision_geometry.reference_q` (the shapes of a joint's housing that
overlap by design); :attr:`CollisionModel.skipped` lists the pairs left out and why.

Speed: the forward kinematics of one q is done here (:func:`mobman.robots.kinematics.link_frames`
is batched over many q and costs about 0.3 ms for one); pairs are culled with bounding
spheres in numpy before coal measures the rest, and the Jacobians of all the pairs are
computed in one batch.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

from mobman.model.collision_geometry import RobotShape, coal_shape, reference_q, robot_geometry
from mobman.model.obstacles import Obstacle
from mobman.robots.kinematics import Chain

__all__ = ["CollisionModel", "Distances", "Obstacle"]


@dataclass(frozen=True, eq=False)
class Distances:
    """The distances of the pairs within the influence distance, at one configuration.

    Attributes
    ----------
    d : (m,) ndarray
        Signed distances, m (negative when penetrating).
    J : (m, nq) ndarray
        dd/dq, one row per pair.
    kind : (m,) ndarray of int
        The obstacle's index, or -1 for a self pair.
    names : tuple of str
        ``"<robot shape> | <obstacle name>"`` or ``"<robot shape> | <robot shape>"``.
    points : (m, 2, 3) ndarray
        The witness points p1 (on the robot) and p2 in the world.
    normals : (m, 3) ndarray
        Unit normals from shape 1 to shape 2.
    """

    d: np.ndarray
    J: np.ndarray
    kind: np.ndarray
    names: tuple[str, ...]
    points: np.ndarray
    normals: np.ndarray

    def __len__(self) -> int:
        return len(self.d)


class CollisionModel:
    """The robot's collision shapes, the obstacles, and the pairs measured between them.

    Make it with :meth:`build`; it holds no state that changes with q.

    Attributes
    ----------
    nq : int
    shapes : tuple of RobotShape
        The robot's collision shapes.
    obstacles : tuple of Obstacle
    pairs : tuple of (str, str)
        The pairs measured, obstacle pairs first (robot shape, other).
    skipped : tuple of (str, str, str)
        The self pairs left out and the rule that did (``same carrier`` is not listed).
    note : str
        Where the robot's shapes came from.
    """

    def __init__(self, robot: Any, shapes: Sequence[RobotShape], obstacles: Sequence[Obstacle],
                 self_pairs: Sequence[tuple[int, int]], skipped: Sequence[tuple[str, str, str]], note: str) -> None:
        self.robot, self.nq, self.note = robot, int(robot.nq), note
        self.shapes, self.obstacles, self.skipped = tuple(shapes), tuple(obstacles), tuple(skipped)
        self._obstacle_geoms = [coal_shape(o.shape, o.size) for o in self.obstacles]
        self._obstacle_tfs = [_transform(o.pose()) for o in self.obstacles]
        self._geoms = [s.geometry for s in shapes] + self._obstacle_geoms
        import coal

        self._coal = coal
        g, n_obs = len(self.shapes), len(self.obstacles)
        a = [i for k in range(n_obs) for i in range(g)] + [i for i, _ in self_pairs]
        b = [g + k for k in range(n_obs) for _ in range(g)] + [j for _, j in self_pairs]
        self._pa, self._pb = np.asarray(a, dtype=np.int64), np.asarray(b, dtype=np.int64)
        self._pa_list, self._pb_list = list(a), list(b)
        self._kind = np.where(self._pb >= g, self._pb - g, -1)
        obs_names = [o.name or f"obstacle {k}" for k, o in enumerate(self.obstacles)]
        names = [s.name for s in self.shapes] + obs_names
        self.pairs = tuple((names[i], names[j]) for i, j in zip(a, b))
        self._names = tuple(f"{x} | {y}" for x, y in self.pairs)
        # constants of the kinematics: carrier index (0 the base, i + 1 link i), offsets, bounding spheres
        self._carrier = np.array([s.carrier + 1 for s in self.shapes], dtype=np.int64)
        self._offsets = np.array([s.offset for s in self.shapes]).reshape(g, 4, 4)
        self._centers = np.array([s.center for s in self.shapes]).reshape(g, 3)
        self._radii = np.r_[[s.radius for s in self.shapes], [o.bounding_radius() for o in self.obstacles]]
        self._obs_centers = np.array([o.position for o in self.obstacles], dtype=float).reshape(n_obs, 3)
        self._chain = Chain(robot)
        self._origins, self._axes, self._prismatic = self._chain.origins, self._chain.axes, self._chain.prismatic

    # ------------------------------------------------------------------ construction
    @classmethod
    def build(cls, robot_spec: Any, model: Any, obstacles: Sequence[Obstacle] = (), *,
              self_collision: bool = True, urdf: Any = None, min_gap: float = 0.0) -> "CollisionModel":
        """The collision model of a robot among obstacles.

        Parameters
        ----------
        robot_spec : RobotSpec
        model : Model or None
            The robot's model (its ``nq`` is checked against the description's).
        obstacles : sequence of Obstacle
        self_collision : bool
            Measure the robot's self pairs too (see the module's rule).
        urdf : str or Path, optional
            The robot's URDF when it is not where its import found it.
        min_gap : float
            Self pairs nearer than this at the reference configuration are left out too (m; a
            controller passes its safety distance: a pair that starts inside it, such as TIAGo's
            wrist shapes 5 mm apart at any q, would leave its damper no solution).

        Returns
        -------
        CollisionModel

        Raises
        ------
        ValueError
            If an obstacle is not an Obstacle, the model is another robot's, or the URDF does not
            give the robot.
        """
        obstacles = tuple(obstacles)
        bad = [f"obstacles[{k}]: expected an Obstacle, got {type(o).__name__}" for k, o in enumerate(obstacles)
               if not isinstance(o, Obstacle)]
        if model is not None and int(getattr(model, "nq", -1)) != robot_spec.nq:
            bad.append(f"model: expected a model of nq = {robot_spec.nq}, got nq = {getattr(model, 'nq', None)}")
        if bad:
            raise ValueError("; ".join(bad))
        shapes, note = robot_geometry(robot_spec, urdf=urdf)
        pairs: list[tuple[int, int]] = []
        skipped: list[tuple[str, str, str]] = []
        if self_collision:
            probe = cls(robot_spec, shapes, (), [], (), note)
            frames = probe._frames(reference_q(robot_spec))
            world = frames[probe._carrier] @ probe._offsets
            for i in range(len(shapes)):
                for j in range(i + 1, len(shapes)):
                    ci, cj = shapes[i].carrier, shapes[j].carrier
                    if ci == cj:
                        continue
                    if abs(ci - cj) == 1:
                        skipped.append((shapes[i].name, shapes[j].name, "parent and child"))
                        continue
                    d = _distance(shapes[i].geometry, _transform(world[i]), shapes[j].geometry,
                                  _transform(world[j]))[0]
                    if d <= 0.0:
                        skipped.append((shapes[i].name, shapes[j].name, f"in contact at the reference q ({d:.3g} m)"))
                    elif d < min_gap:
                        skipped.append((shapes[i].name, shapes[j].name,
                                        f"{d:.3g} m apart at the reference q, inside the gap {min_gap:g} m"))
                    else:
                        pairs.append((i, j) if ci < cj else (j, i))
        return cls(robot_spec, shapes, obstacles, pairs, skipped, note)

    # ------------------------------------------------------------------ kinematics
    def _frames(self, q: np.ndarray) -> np.ndarray:
        """The base frame and each link's frame (after its joint) in the world: (n + 1, 4, 4)."""
        return self._chain.frames(q)

    def shape_poses(self, q: Any) -> np.ndarray:
        """The robot's shapes in the world at q.

        Parameters
        ----------
        q : (nq,) array_like

        Returns
        -------
        (G, 4, 4) ndarray
            In the order of :attr:`shapes`.
        """
        return self._frames(self._q(q))[self._carrier] @ self._offsets

    def _q(self, q: Any) -> np.ndarray:
        q = np.asarray(q, dtype=float)
        if q.shape != (self.nq,) or not np.all(np.isfinite(q)):
            raise ValueError(f"q: expected {self.nq} finite numbers, got shape {q.shape}")
        return q

    def _placed(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Frames, shape poses and bounding-sphere centres (robot shapes, then obstacles)."""
        frames = self._frames(q)
        carriers = frames[self._carrier]
        world = carriers @ self._offsets
        centers = np.einsum("gij,gj->gi", carriers[:, :3, :3], self._centers) + carriers[:, :3, 3]
        return frames, world, np.vstack([centers, self._obs_centers])

    def _tfs_at(self, world: np.ndarray) -> "_Transforms":
        return _Transforms(world, self._obstacle_tfs)

    # ------------------------------------------------------------------ distances
    def evaluate(self, q: Any, influence: float = 0.3) -> Distances:
        """The distances below ``influence`` at q and their gradients dd/dq.

        Parameters
        ----------
        q : (nq,) array_like
            [x, y, theta, q_1..q_n].
        influence : float
            Pairs whose distance is at or above it are left out (inf: every pair).

        Returns
        -------
        Distances
            In the order of :attr:`pairs` (obstacle pairs first).

        Raises
        ------
        ValueError
            If q is not nq finite numbers or ``influence`` is not a positive number.
        """
        q = self._q(q)
        if not (isinstance(influence, (int, float)) and influence > 0):
            raise ValueError(f"influence: expected a positive number (m) or inf, got {influence!r}")
        frames, world, centers = self._placed(q)
        lower = np.linalg.norm(centers[self._pa] - centers[self._pb], axis=1) - self._radii[self._pa] - \
            self._radii[self._pb]
        candidates = np.flatnonzero(lower < influence)
        geoms, tfs = self._geoms, self._tfs_at(world)
        pa, pb = self._pa_list, self._pb_list
        req, distance, result = _request(), self._coal.distance, self._coal.DistanceResult
        rows, d, p1, p2, nrm = [], [], [], [], []
        for p in candidates.tolist():
            a, b = pa[p], pb[p]
            res = result()
            dist = distance(geoms[a], tfs[a], geoms[b], tfs[b], req, res)
            if dist < influence:
                rows.append(p)
                d.append(dist)
                p1.append(res.getNearestPoint1())
                p2.append(res.getNearestPoint2())
                nrm.append(res.normal)
        rows_a = np.asarray(rows, dtype=np.int64)
        m = len(rows_a)
        points = np.stack([np.asarray(p1).reshape(m, 3), np.asarray(p2).reshape(m, 3)], axis=1)
        normals = np.asarray(nrm, dtype=float).reshape(m, 3)
        jac = np.zeros((m, self.nq))
        if m:
            ca = self._carrier[self._pa[rows_a]]
            jac -= self._point_jacobians(frames, points[:, 0], normals, ca)
            self_rows = np.flatnonzero(self._kind[rows_a] < 0)
            if len(self_rows):
                cb = self._carrier[self._pb[rows_a[self_rows]]]
                jac[self_rows] += self._point_jacobians(frames, points[self_rows, 1], normals[self_rows], cb)
        return Distances(d=np.asarray(d, dtype=float).reshape(m), J=jac, kind=self._kind[rows_a].copy(),
                         names=tuple(self._names[r] for r in rows), points=points, normals=normals)

    def _point_jacobians(self, frames: np.ndarray, p: np.ndarray, n: np.ndarray, carrier: np.ndarray) -> np.ndarray:
        """n_k^T J(p_k) for points p_k held on carriers carrier_k (0 the base, i + 1 link i): (m, nq)."""
        m, n_links = len(p), len(self._origins)
        out = np.zeros((m, self.nq))
        out[:, 0], out[:, 1] = n[:, 0], n[:, 1]
        r = p - frames[0, :3, 3]
        out[:, 2] = n[:, 1] * r[:, 0] - n[:, 0] * r[:, 1]             # n . (e_z x r)
        if n_links:
            axes = np.einsum("lij,lj->li", frames[1:, :3, :3], self._axes)       # (n, 3) world axes
            origins = frames[1:, :3, 3]
            lever = p[:, None, :] - origins[None]                                # (m, n, 3)
            rot = np.einsum("mlj,mj->ml", np.cross(axes[None], lever), n)        # n . (a x (p - o))
            cols = np.where(self._prismatic[None], n @ axes.T, rot)
            cols[np.arange(n_links)[None] >= carrier[:, None]] = 0.0             # joints below the carrier
            out[:, 3:] = cols
        return out

    def min_distance_per_obstacle(self, Q: Any) -> np.ndarray:
        """The robot's smallest distance to each obstacle over many configurations.

        Parameters
        ----------
        Q : (N, nq) array_like
            Configurations (rows with a non-finite number are skipped).

        Returns
        -------
        (n_obstacles,) ndarray
            m; inf for every obstacle when no row is finite.
        """
        Q = np.atleast_2d(np.asarray(Q, dtype=float))
        if Q.ndim != 2 or Q.shape[1] != self.nq:
            raise ValueError(f"Q: expected an array of shape (N, {self.nq}), got {Q.shape}")
        n_obs = len(self.obstacles)
        best = np.full(n_obs, np.inf)
        obstacle_pairs = np.flatnonzero(self._kind >= 0)
        for q in Q[np.all(np.isfinite(Q), axis=1)]:
            _, world, centers = self._placed(q)
            pa, pb = self._pa[obstacle_pairs], self._pb[obstacle_pairs]
            lower = np.linalg.norm(centers[pa] - centers[pb], axis=1) - self._radii[pa] - self._radii[pb]
            tfs = self._tfs_at(world)
            for k in np.argsort(lower).tolist():
                o = int(self._kind[obstacle_pairs[k]])
                if lower[k] >= best[o]:
                    continue
                a, b = int(pa[k]), int(pb[k])
                best[o] = min(best[o], _distance(self._geoms[a], tfs[a], self._geoms[b], tfs[b])[0])
        return best


def _transform(t: np.ndarray) -> Any:
    import coal

    return coal.Transform3s(np.ascontiguousarray(t[:3, :3]), np.ascontiguousarray(t[:3, 3]))


class _Transforms:
    """The shapes' coal transforms at one configuration, made when first asked for (obstacles' fixed)."""

    def __init__(self, world: np.ndarray, fixed: Sequence[Any]) -> None:
        self._world, self._fixed, self._made = world, fixed, [None] * len(world)

    def __getitem__(self, k: int) -> Any:
        if k >= len(self._made):
            return self._fixed[k - len(self._made)]
        t = self._made[k]
        if t is None:
            t = self._made[k] = _transform(self._world[k])
        return t


#: GJK's tolerance (coal's default is 1e-6): distances good to about 1e-9 m, so that their
#: differences over small steps of q are smooth (a finite-difference check, a damper's rate).
GJK_TOLERANCE = 1e-9

_REQUEST: list = []


def _request() -> Any:
    if not _REQUEST:
        import coal

        req = coal.DistanceRequest()
        req.enable_signed_distance = True
        req.gjk_tolerance = GJK_TOLERANCE
        _REQUEST.append(req)
    return _REQUEST[0]


def _distance(g1: Any, t1: Any, g2: Any, t2: Any) -> tuple[float, np.ndarray, np.ndarray, np.ndarray]:
    """coal's signed distance, witness points and the unit normal from shape 1 to shape 2."""
    import coal

    res = coal.DistanceResult()
    d = coal.distance(g1, t1, g2, t2, _request(), res)
    return float(d), res.getNearestPoint1(), res.getNearestPoint2(), res.normal
