"""The typed tables of what the world adds and what the robot runs on: [disturbance],
[noise], [actuators] and [plant] (part of :mod:`mobman.scenarios.config`, which re-exports
them)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar

from mobman.scenarios import schema as S
from mobman.scenarios.schema import Table, option as _opt, required as _required
from mobman.scenarios.values import _EXPR, _NONNEG, _POS_ARRAY, Expression

__all__ = ["DisturbanceConfig", "NoiseConfig", "ActuatorsConfig", "PlantConfig"]


# ------------------------------------------------------------------------ effects
@dataclass(frozen=True, kw_only=True)
class DisturbanceConfig(Table):
    """[disturbance]: external torques at the actuators.

    Parameters
    ----------
    torque : tuple of (str or float)
        One expression of t per actuator (checked against the robot at build).
    """

    PATH: ClassVar[str] = "disturbance"
    torque: tuple[Expression, ...] = _required(S.array(_EXPR, min_len=1))


@dataclass(frozen=True, kw_only=True)
class NoiseConfig(Table):
    """[noise]: band-limited sensor noise; fields at None take ``SensorNoise``'s defaults.

    Parameters
    ----------
    q_std, eta_std : float, optional
        Standard deviations of the measured q and eta.
    bandwidth : float, optional
        Hz.
    components : int, optional
        Sinusoids per channel.
    seed : int, optional
    """

    PATH: ClassVar[str] = "noise"
    q_std: float | None = _opt(_NONNEG)
    eta_std: float | None = _opt(_NONNEG)
    bandwidth: float | None = _opt(S.number(gt=0.1, hi=1e6))
    components: int | None = _opt(S.number(lo=1, hi=1000, integer=True))
    seed: int | None = _opt(S.number(lo=0, hi=2**63 - 1, integer=True))


@dataclass(frozen=True, kw_only=True)
class ActuatorsConfig(Table):
    """[actuators]: actuator limits.

    Parameters
    ----------
    saturation : float or tuple of float
        |tau_i| <= saturation (one number for all, or one per actuator).
    """

    PATH: ClassVar[str] = "actuators"
    saturation: float | tuple[float, ...] = _required(_POS_ARRAY)


# ------------------------------------------------------------------------ the plant
_FRICTION = S.either(S.number(lo=0, hi=100), S.array(S.number(lo=0, hi=100), length=3),
                     what="a friction coefficient or 3 of them (sliding, torsional, rolling)")


@dataclass(frozen=True, kw_only=True)
class PlantConfig(Table):
    """[plant]: what the controller drives: the ideal plant (the reduced model as an ODE) or
    MuJoCo (:class:`mobman.plants.mujoco.MujocoPlant`: contact, slip, rocking).

    Every MuJoCo field left out takes the MuJoCo plant's default
    (:data:`mobman.plants.mujoco.PLANT_DEFAULTS`, then :class:`~mobman.plants.mjcf.MjcfOptions`'s).

    Parameters
    ----------
    engine : {"ode", "mujoco", "kinematic"}
        Default "ode". "kinematic": the velocity command integrated exactly, the base rolling, no
        dynamics (:mod:`mobman.plants.kinematic`; needs ``[interface] command = "velocity"``).
    friction : float or 3 floats, optional
        Wheel-ground friction (one number: sliding, without torsional or rolling friction).
    timestep : float, optional
        MuJoCo's step, s.
    cone : {"elliptic", "pyramidal"}, optional
    noslip_iterations : int, optional
    solref : 2 floats, optional
        Contact reference (time constant, damping ratio).
    wheel_shape : {"ellipsoid", "cylinder"}, optional
    wheel_inertia : float, optional
        The smallest wheel spin inertia written (MuJoCo's floor), kg m^2.
    caster_clearance : float, optional
        Gap between the casters and the ground with the base level, m.
    """

    PATH: ClassVar[str] = "plant"
    engine: str = _opt(S.string(choices=("ode", "mujoco", "kinematic")), "ode")
    friction: float | tuple[float, ...] | None = _opt(_FRICTION)
    timestep: float | None = _opt(S.number(gt=0, hi=0.1))
    cone: str | None = _opt(S.string(choices=("elliptic", "pyramidal")))
    noslip_iterations: int | None = _opt(S.number(integer=True, lo=0, hi=1000))
    solref: tuple[float, ...] | None = _opt(S.array(S.number(gt=0, hi=10), length=2))
    wheel_shape: str | None = _opt(S.string(choices=("ellipsoid", "cylinder")))
    wheel_inertia: float | None = _opt(S.number(gt=0, hi=1e6))
    caster_clearance: float | None = _opt(S.number(lo=0, hi=10))

    def _check(self, path: str, errors: list[str]) -> None:
        if self.engine != "mujoco":
            for k in self.mujoco_options():
                errors.append(f"{path}.{k}: a MuJoCo option; expected engine = 'mujoco', got engine = '{self.engine}'")

    def mujoco_options(self) -> dict[str, Any]:
        """The MuJoCo fields that are set, as :class:`~mobman.plants.mjcf.MjcfOptions` names them."""
        out = {k: v for k, v in self.to_dict().items() if k != "engine"}
        if "friction" in out:
            f = out["friction"]
            out["friction"] = (float(f), 0.0, 0.0) if isinstance(f, (int, float)) else tuple(f)
        if "wheel_inertia" in out:
            out["min_wheel_inertia"] = out.pop("wheel_inertia")
        return out
