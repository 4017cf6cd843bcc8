"""What a sweep runs: grid axes, random draws and :class:`SweepSpec`, with their parsers.

Fields are scenario field paths (:mod:`mobman.scenarios.fields`); a grid or a draw needs a
dotted one (``controller.K1``, ``robot.m2``, ``initial.q[2]``).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from typing import Any, Mapping

import numpy as np

from mobman.scenarios import fields

__all__ = ["Axis", "Draw", "SweepSpec", "parse_grid", "parse_sample", "iter_fields", "DISTRIBUTIONS"]

DISTRIBUTIONS = ("uniform", "normal", "loguniform")


@dataclass(frozen=True)
class Axis:
    """A grid axis: a scenario field and the values it takes."""

    field: str
    values: tuple

    def __post_init__(self) -> None:
        _check_field(self.field, "grid")
        if not self.values:
            raise ValueError(f"grid {self.field}: expected at least one value")


@dataclass(frozen=True)
class Draw:
    """Random draws of one field: ``dist`` in {"uniform", "normal", "loguniform"} with
    parameters (a, b) = (low, high) or (mean, std); ``relative`` multiplies the nominal value."""

    field: str
    dist: str
    a: float
    b: float
    relative: bool = False

    def __post_init__(self) -> None:
        _check_field(self.field, "sample")
        if self.dist not in DISTRIBUTIONS:
            raise ValueError(f"sample {self.field}: expected a distribution of {', '.join(DISTRIBUTIONS)}, "
                             f"got {self.dist!r}")
        if not (math.isfinite(self.a) and math.isfinite(self.b)):
            raise ValueError(f"sample {self.field}: expected finite parameters, got {self.a}, {self.b}")
        if self.dist == "normal" and self.b < 0:
            raise ValueError(f"sample {self.field}: normal standard deviation must be >= 0, got {self.b}")
        if self.dist in ("uniform", "loguniform") and self.b < self.a:
            raise ValueError(f"sample {self.field}: {self.dist} needs LOW <= HIGH, got {self.a}:{self.b}")
        if self.dist == "loguniform" and self.a <= 0:
            raise ValueError(f"sample {self.field}: loguniform needs LOW > 0, got {self.a}")

    def draw(self, rng: np.random.Generator, n: int) -> np.ndarray:
        """``n`` draws from ``rng``.

        Parameters
        ----------
        rng : numpy.random.Generator
        n : int

        Returns
        -------
        numpy.ndarray
            Shape (n,).
        """
        if self.dist == "uniform":
            return rng.uniform(self.a, self.b, n)
        if self.dist == "normal":
            return rng.normal(self.a, self.b, n)
        return np.exp(rng.uniform(math.log(self.a), math.log(self.b), n))


def _check_field(name: str, what: str) -> None:
    if not isinstance(name, str) or not fields.FIELD_PATTERN.fullmatch(name) or "." not in name:
        raise ValueError(f"{what} field {name!r}: expected a dotted scenario key such as controller.K1, "
                         "robot.m2 or initial.q[2]")


def _number(text: str, what: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise ValueError(f"{what}: expected a number, got {text!r}") from None
    if not math.isfinite(v):
        raise ValueError(f"{what}: expected a finite number, got {text!r}")
    return v


def parse_grid(text: str) -> Axis:
    """``"controller.K=0.5:5:10"`` (START:STOP:COUNT, both ends included) or
    ``"controller.inverse=dls,pinv"`` (a list, each value read by
    :func:`mobman.scenarios.fields.parse_value`) -> :class:`Axis`.

    Raises
    ------
    ValueError
        Naming the part that is wrong.
    """
    key, spec = fields.split_assignment(text, "grid", "FIELD=START:STOP:COUNT or FIELD=V1,V2,...")
    _check_field(key, "grid")
    parts = spec.split(":")
    if len(parts) == 3 and "," not in spec:
        start = _number(parts[0], f"grid {key} START")
        stop = _number(parts[1], f"grid {key} STOP")
        try:
            count = int(parts[2])
        except ValueError:
            raise ValueError(f"grid {key} COUNT: expected a whole number >= 1, got {parts[2]!r}") from None
        if count < 1:
            raise ValueError(f"grid {key} COUNT: expected a whole number >= 1, got {count}")
        values = tuple(float(v) for v in np.linspace(start, stop, count))
        return Axis(key, values)
    if len(parts) != 1:
        raise ValueError(f"grid {key}: expected START:STOP:COUNT or a comma-separated list, got {spec!r}")
    try:
        values = tuple(fields.parse_value(v) for v in spec.split(",") if v.strip())
    except ValueError as exc:
        raise ValueError(f"grid {key}: {exc}") from None
    return Axis(key, values)


def parse_sample(text: str) -> Draw:
    """``"robot.m2=uniform:2:4"``, ``"robot.m2=normal:3:0.3"``, ``"controller.K1=loguniform:10:1000"``;
    ``"robot.m2*=uniform:0.7:1.3"`` multiplies the scenario's value -> :class:`Draw`.

    Raises
    ------
    ValueError
        Naming the part that is wrong.
    """
    key, spec = fields.split_assignment(text, "sample",
                                        f"FIELD=DIST:A:B (DIST one of {', '.join(DISTRIBUTIONS)})")
    relative = key.endswith("*")
    key = key.rstrip("*").strip()
    parts = spec.split(":")
    if len(parts) != 3:
        raise ValueError(f"sample {key}: expected DIST:A:B, e.g. uniform:2:4 or normal:3:0.3, got {spec!r}")
    return Draw(key, parts[0].strip(), _number(parts[1], f"sample {key} A"), _number(parts[2], f"sample {key} B"),
                relative)


@dataclass(frozen=True)
class SweepSpec:
    """What a sweep runs.

    Parameters
    ----------
    scenario : str
        Built-in scenario name or TOML path.
    controller : {"seed", "improved"}
    grid : sequence of Axis
        Cartesian product, first axis slowest.
    samples : sequence of Draw
    n_samples : int
        Draws per grid point (0 without draws; 1 or more with them).
    seed : int
    overrides : mapping
        Fixed overrides of every run (``--set``).
    """

    scenario: str
    controller: str = "seed"
    grid: tuple = ()
    samples: tuple = ()
    n_samples: int = 0
    seed: int = 0
    overrides: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        object.__setattr__(self, "grid", tuple(self.grid))
        object.__setattr__(self, "samples", tuple(self.samples))
        object.__setattr__(self, "overrides", dict(self.overrides))
        if self.controller not in ("seed", "improved"):
            raise ValueError(f"controller: expected 'seed' or 'improved', got {self.controller!r}")
        if not isinstance(self.n_samples, (int, np.integer)) or self.n_samples < 0:
            raise ValueError(f"samples: expected a whole number >= 0, got {self.n_samples!r}")
        if self.samples and self.n_samples < 1:
            raise ValueError("samples: random draws (--sample) need --samples N with N >= 1")
        if not isinstance(self.seed, (int, np.integer)) or self.seed < 0:
            raise ValueError(f"seed: expected a whole number >= 0, got {self.seed!r}")
        names = [a.field for a in self.grid] + [d.field for d in self.samples]
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup:
            raise ValueError(f"grid/sample: field {dup[0]!r} is given more than once")

    @property
    def n_runs(self) -> int:
        """Number of runs."""
        n = 1
        for a in self.grid:
            n *= len(a.values)
        return n * max(1, self.n_samples if self.samples else 1)

    def to_dict(self) -> dict:
        """JSON-ready form (what sweep.json holds)."""
        return {"scenario": self.scenario, "controller": self.controller,
                "grid": [{"field": a.field, "values": list(a.values)} for a in self.grid],
                "samples": [{"field": d.field, "dist": d.dist, "a": d.a, "b": d.b, "relative": d.relative}
                            for d in self.samples],
                "n_samples": int(self.n_samples), "seed": int(self.seed), "overrides": dict(self.overrides)}

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> "SweepSpec":
        """Inverse of :meth:`to_dict`."""
        return cls(scenario=data["scenario"], controller=data.get("controller", "seed"),
                   grid=[Axis(a["field"], tuple(a["values"])) for a in data.get("grid", [])],
                   samples=[Draw(d["field"], d["dist"], float(d["a"]), float(d["b"]), bool(d.get("relative")))
                            for d in data.get("samples", [])],
                   n_samples=int(data.get("n_samples", 0)), seed=int(data.get("seed", 0)),
                   overrides=dict(data.get("overrides", {})))

    def base_scenario(self):
        """The scenario with the fixed overrides applied (loaded and validated once per spec).

        Returns
        -------
        mobman.scenarios.Scenario

        Raises
        ------
        ValueError
            Unknown scenario or overrides it rejects.
        """
        cached = self.__dict__.get("_base")
        if cached is None:
            from mobman.scenarios import load_scenario

            cached = load_scenario(self.scenario, self.overrides)   # validated once, overrides included
            object.__setattr__(self, "_base", cached)   # not a field: no effect on eq, repr, digest
        return cached

    def tasks(self) -> list[dict]:
        """Every run's inputs, in run order.

        Returns
        -------
        list of dict
            With "run", "grid_index", "sample" (-1 without draws) and "inputs" (field -> value).
        """
        base = self.base_scenario()
        grids = [list(a.values) for a in self.grid]
        points = [()]
        for vals in grids:
            points = [p + (v,) for p in points for v in vals]
        n_s = self.n_samples if self.samples else 0
        rng = np.random.default_rng(self.seed)
        draws = np.array([d.draw(rng, n_s) for d in self.samples]).reshape(len(self.samples), n_s)
        nominal = {d.field: _nominal(base.data, d.field) for d in self.samples if d.relative}
        out = []
        run = 0
        for gi, point in enumerate(points):
            for si in range(max(1, n_s)):
                inputs = {a.field: v for a, v in zip(self.grid, point)}
                for k, d in enumerate(self.samples):
                    v = float(draws[k, si])
                    inputs[d.field] = nominal[d.field] * v if d.relative else v
                out.append({"run": run, "grid_index": gi, "sample": si if n_s else -1, "inputs": inputs})
                run += 1
        return out

    def digest(self) -> str:
        """A hash of the specification (a resumed sweep must have the same)."""
        import hashlib

        return hashlib.sha256(json.dumps(self.to_dict(), sort_keys=True, default=str).encode()).hexdigest()[:16]


def _nominal(data: Mapping[str, Any], field_name: str) -> float:
    """The scenario's value of a field (a preset's default when not overridden), as a float."""
    fields.resolve(data, field_name)   # a field that cannot exist is its own error
    try:
        value = fields.get_field(data, field_name)
    except ValueError:
        raise ValueError(f"sample {field_name}*: relative draws need a value to scale, and the scenario "
                         "has none for this field") from None
    try:
        return float(value)
    except (TypeError, ValueError):
        raise ValueError(f"sample {field_name}*: relative draws need a numeric value, the scenario has "
                         f"{value!r}") from None


def iter_fields(spec: SweepSpec) -> list[str]:
    """The input columns of the table: the grid's fields, then the draws'."""
    return [a.field for a in spec.grid] + [d.field for d in spec.samples]
