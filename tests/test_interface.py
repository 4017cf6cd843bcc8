"""The velocity command interface (mobman.sim.interface): the servo against its analytic step
response, at first order in the servo period; the effort, rate and base limits and the command
timeout holding; the sampled improved controller converging to its continuous loop at first
order in T; bad input named."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from mobman.sim.interface import Interface, ServoPlant, base_limits, servo_step_response


class _Inertia:
    """A plant of ne decoupled inertias m_i, integrated exactly under a held torque
    (eta_i += h tau_i / m_i; q follows eta)."""

    def __init__(self, m: np.ndarray) -> None:
        self.m = np.asarray(m, float)
        self.nq, self.ne = 3 + self.m.size - 2, self.m.size
        self.evaluations = 0
        self._x = np.zeros(self.nq + self.ne)
        self._tau = np.zeros(self.ne)

    def reset(self, q0, eta0):
        self._x = np.r_[q0, eta0].astype(float)

    def reading(self):
        return self._x

    state = reading

    def hold(self, tau):
        self._tau = np.array(tau, float)

    def advance(self, t0, t1):
        h = t1 - t0
        nq = self.nq
        eta = self._x[nq:]
        self._x[nq:] = eta + h * self._tau / self.m
        self.evaluations += 1

    def record(self, k):
        pass


class _Model:
    """What the servo reads of a model: H (base rows (x, y, theta) from eta[0:2] = (v, omega)),
    H^T B = I and Mbar = diag(m)."""

    def __init__(self, m: np.ndarray, robot=None) -> None:
        self.m = np.asarray(m, float)
        self.ne = self.m.size
        self.robot = robot

    def constraint_basis(self, q):
        n = self.ne
        H = np.zeros((n + 1, n))
        H[0, 0], H[1, 0] = math.cos(q[2]), math.sin(q[2])
        H[2, 1] = 1.0
        H[3:, 2:] = np.eye(n - 2)
        return H

    def reduced_input_map(self, q):
        return np.eye(self.ne)

    def reduced_mass(self, q):
        return np.diag(self.m)


def _servo(m, iface, effort=np.inf, n_out=1):
    m = np.asarray(m, float)
    inner = _Inertia(m)
    s = ServoPlant(inner, _Model(m), iface, effort=np.full(m.size, effort), n_out=n_out)
    s.reset(np.zeros(inner.nq), np.zeros(m.size))
    return s


def _step(rate: float, t_end: float = 0.05, w: float = 200.0):
    """The arm joint's velocity after a unit step command, every servo tick."""
    iface = Interface(command="velocity", servo_rate=rate, servo_bandwidth=w, timeout=10.0)
    s = _servo([10.0, 2.0, 0.5], iface)
    s.command(0.0, np.array([0.0, 0.0, 1.0]), np.zeros(3))
    n = int(round(t_end * rate))
    v = np.empty(n + 1)
    v[0] = 0.0
    for k in range(n):
        s.advance(k / rate, (k + 1) / rate)
        v[k + 1] = s.reading()[-1]
    return np.arange(n + 1) / rate, v


def test_servo_step_response_converges_to_the_analytic_one_at_first_order():
    """The PI loop with both poles at w/2: 1 - exp(-a t)(1 - a t); the tick's hold perturbs it by
    O(1/servo_rate): doubling the rate halves the distance."""
    errs = []
    for rate in (4000.0, 8000.0, 16000.0):
        t, v = _step(rate)
        errs.append(np.abs(v - servo_step_response(t, 200.0)).max())
    orders = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    assert errs[-1] < 5e-3, errs
    assert np.all((orders > 0.85) & (orders < 1.15)), (errs, orders)


def test_servo_is_exact_for_its_discrete_recursion():
    """On a pure inertia, one tick of the servo is the linear recursion of a held PI law:
    [e, I] -> [e - a e - a^2/4 I, I + h e], a = w h (velocity error e, integral I)."""
    rate, w = 1000.0, 200.0
    t, v = _step(rate, t_end=0.02, w=w)
    h, a = 1 / rate, w / rate
    e, integ, out = 1.0, 0.0, [0.0]
    for _ in range(t.size - 1):
        e, integ = e - a * e - a * w * 0.25 * integ, integ + h * e
        out.append(1.0 - e)
    np.testing.assert_allclose(v, out, rtol=0, atol=1e-12)


def test_effort_limit_holds_and_the_integral_does_not_wind_up():
    """A torque limit far below what the step asks: the servo never exceeds it; once the speed
    is reached, the loop settles without the long overshoot of a wound-up integral."""
    iface = Interface(command="velocity", servo_rate=1000.0, servo_bandwidth=200.0, timeout=10.0)
    s = _servo([10.0, 2.0, 0.5], iface, effort=1.0, n_out=1)
    s.command(0.0, np.array([0.0, 0.0, 1.0]), np.zeros(3))
    taus, vs = [], []
    for k in range(1500):
        s.advance(k / 1000, (k + 1) / 1000)
        taus.append(s._tau.copy())
        vs.append(s.reading()[-1])
    assert np.abs(taus).max() <= 1.0 + 1e-12
    assert np.max(vs) < 1.05, np.max(vs)            # at most 5 % overshoot after 0.5 s at the limit
    assert abs(vs[-1] - 1.0) < 1e-3


def test_limit_effort_keeps_the_hold_and_scales_the_demand_as_a_whole():
    """Past a limit, the integral's part stays and the acceleration's part is scaled by the
    largest share that fits: inside every limit, one actuator at its limit, the demand's
    direction kept; inside the limits, the demand unchanged."""
    from mobman.sim.interface import limit_effort

    hold, motion, effort = np.array([0.0, 5.0, -1.0]), np.array([10.0, 2.0, -3.0]), np.array([4.0, 6.0, 50.0])
    tau, s = limit_effort(hold, motion, effort)
    assert np.all(np.abs(tau) <= effort + 1e-12)
    np.testing.assert_allclose(tau - hold, s * motion, rtol=0, atol=1e-12)
    assert s == pytest.approx(min(4.0 / 10.0, 1.0 / 2.0))
    assert np.any(np.isclose(np.abs(tau), effort))
    tau, s = limit_effort(hold, 0.1 * motion, effort)
    assert s == 1.0 and np.array_equal(tau, hold + 0.1 * motion)


def test_base_speed_acceleration_and_timeout_hold():
    """The base's (v, omega) setpoint stays within its speed and acceleration limits; with no
    command for longer than the timeout it goes to zero."""
    iface = Interface(command="velocity", servo_rate=1000.0, speed=0.5, reverse=0.1, turn=1.0, accel=1.0,
                      turn_accel=2.0, timeout=0.1)
    s = _servo([10.0, 2.0, 0.5], iface, n_out=1)
    s.command(0.0, np.array([5.0, -5.0, 0.0]), np.zeros(3))
    vw = []
    for k in range(800):
        s.advance(k / 1000, (k + 1) / 1000)
        vw.append(s._vw.copy())
    vw = np.array(vw)
    assert vw[:, 0].max() <= 0.5 + 1e-12 and vw[:, 1].min() >= -1.0 - 1e-12
    assert np.abs(np.diff(vw[:, 0])).max() <= 1.0e-3 + 1e-12     # accel * servo period
    assert np.abs(np.diff(vw[:, 1])).max() <= 2.0e-3 + 1e-12
    np.testing.assert_allclose(vw[99], [0.1, -0.2], atol=1e-12)   # ramping at its limits until the timeout
    assert np.all(np.abs(vw[-100:]) < 1e-12)                      # stopped: no command since t = 0


def test_limits_from_the_robot():
    """TIAGo's base limits are PAL's diff-drive configuration's; another robot's come from its
    wheels' rate limit; an interface's own value wins."""
    from mobman import robots

    thesis = robots.get("thesis_5dof")
    lim = base_limits(thesis, Interface(command="velocity"))
    assert math.isinf(lim["speed"]) and lim["timeout"] == 0.25
    spec = dataclasses.replace(thesis, base=dataclasses.replace(thesis.base, wheel_velocity_limit=10.0))
    lim = base_limits(spec, Interface(command="velocity"))
    assert lim["speed"] == pytest.approx(10.0 * spec.base.wheel_radius)
    assert lim["turn"] == pytest.approx(10.0 * spec.base.wheel_radius / spec.base.half_track)
    try:
        tiago = robots.get("tiago")
    except (ModuleNotFoundError, FileNotFoundError) as exc:
        pytest.skip(f"TIAGo's URDF: {exc}")
    lim = base_limits(tiago, Interface(command="velocity", speed=0.3))
    assert lim["speed"] == 0.3 and lim["reverse"] == 0.2 and lim["turn"] == pytest.approx(math.radians(120))
    assert lim["accel"] == 1.0 and lim["timeout"] == 0.25


@pytest.mark.parametrize("fields, words", [
    ({"command": "position"}, "interface.command: expected one of torque, velocity, got 'position'"),
    ({"command": "velocity", "speed": -1.0}, "interface.speed: expected a non-negative number"),
    ({"command": "velocity", "servo_rate": 0.0}, "interface.servo_rate: expected a positive number"),
])
def test_bad_interfaces_are_named(fields, words):
    with pytest.raises(ValueError, match=words.replace("(", r"\(").replace(")", r"\)")):
        Interface(**fields)


def test_servo_rate_below_the_control_rate_is_refused():
    with pytest.raises(ValueError, match="interface.servo_rate: expected at least the control rate 200 Hz, got 100 Hz"):
        Interface(command="velocity", servo_rate=100.0).check_rate(200.0)
    with pytest.raises(ValueError, match="needs a sampled controller"):
        Interface(command="velocity").check_rate(None)
    Interface(command="velocity").check_rate(100.0)


def test_scenario_input_and_cli_exit_codes(tmp_path, capsys):
    """[interface] in a scenario: a bad value is one line and exit 2 on the command line."""
    from mobman.cli import main

    for sets, words in ((["interface.command=position"], "interface.command"),
                        (["interface.command=velocity", "interface.servo_rate=50", "sim.control_rate=100"],
                         "interface.servo_rate"),
                        (["interface.command=velocity", "interface.accel=-1", "sim.control_rate=100"],
                         "interface.accel")):
        args = ["run", "case1", "--out", str(tmp_path / "o")]
        for s in sets:
            args += ["--set", s]
        assert main(args) == 2, words
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and words in err, err


def test_velocity_interface_runs_the_kinematic_level_and_records_the_servo_torques():
    """On the ideal plant at 100 Hz: the estimates stay at p_hat(0), the recorded tau is the
    servo's (inside the effort limits), the metadata names the interface, the controller's step
    times are recorded, and the case-1 end effector follows."""
    from mobman.scenarios import load_scenario

    sc = load_scenario("case1-z1", {"sim.control_rate": 100.0, "interface.command": "velocity",
                                    "actuators.saturation": 100.0, "sim.t_final": 4.0})
    plant, ctrl, ref, kw = sc.build("improved")
    from mobman.sim import simulate

    r = simulate(plant, ctrl, ref, **kw)
    assert r.success, r.message
    assert np.all(r.p_hat == r.p_hat[0])
    assert np.abs(r.tau).max() <= 100.0 + 1e-9 and np.abs(r.tau).max() > 0
    assert r.metadata["interface"]["command"] == "velocity"
    assert r.metadata["control"]["steps"] == 401 and r.metadata["control"]["step_mean_s"] > 0
    assert "base_command" in r.extras
    e = np.linalg.norm(r.ee - r.ee_d, axis=1)
    assert e[r.t >= 3.0].max() < 5e-3, e[r.t >= 3.0].max()


def test_sampled_improved_controller_converges_to_its_continuous_loop_at_first_order():
    """The improved controller (task-priority level, adaptive torque level with its normalised
    update and anti-windup off, fixed gains) sampled every T: halving T halves the distance to
    the continuous loop (a tight-tolerance run)."""
    from mobman.scenarios import load_scenario
    from mobman.sim import simulate

    ov = {"improved.K1": 20.0, "improved.Gamma": 1.0, "improved.adaptation_horizon": 0.05, "sim.t_final": 0.5}
    plant, ctrl, ref, kw = load_scenario("case1-z1", ov).build("improved")
    run = dict(q0=kw["q0"], eta0=kw["eta0"], t_final=0.5, dt=0.01)
    cont = simulate(plant, ctrl, ref, method="ROS34PW2", rtol=1e-10, atol=1e-12, **run)
    assert cont.success, cont.message
    errs = []
    for rate in (400.0, 800.0, 1600.0):
        r = simulate(plant, ctrl, ref, control_rate=rate, substeps=2, **run)
        assert r.success, r.message
        errs.append(np.abs(r.ee - cont.ee).max())
    orders = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    assert np.all((orders > 0.8) & (orders < 1.2)), (errs, orders)


@pytest.mark.parametrize("d", [0, 1, 2, 3])
def test_sampled_share_is_half_the_delayed_loops_stability_bound(d):
    """e_k+1 = e_k - a e_k-d (the velocity loop held over a period, d periods of delay) decays
    for a just below 2 sampled_share(d) and grows just above it; sampled_share(d) itself decays."""
    from mobman.control.defaults import sampled_share

    def grows(a: float) -> bool:
        e = [1.0] * (d + 1)
        for _ in range(4000):
            e.append(e[-1] - a * e[-1 - d])
        return abs(e[-1]) > 1.0

    bound = 2 * sampled_share(d)
    assert not grows(0.99 * bound) and grows(1.01 * bound)
    assert not grows(sampled_share(d))
    assert sampled_share(0) == pytest.approx(1.0) and sampled_share(1) == pytest.approx(0.5)
