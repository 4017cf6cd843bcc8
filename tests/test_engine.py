"""The recursive model engine (issue 12): general geometry, prismatic joints, any chain length.

- General robots (skewed axis, full rpy origins, off-axis CoMs, full inertia tensors) with
  revolute and prismatic joints, up to the longest chain a RobotSpec allows, against
  Pinocchio loading mobman's URDF export: M, C (Christoffel), C qd, G, EE, Mbar, Cbar, Gbar,
  Y p and the momentum regressors;
- the compiled path's model pieces (plain Python, no numba) with prismatic joints against
  the numeric model;
- code generation: a sum of tens of thousands of terms compiles, the recursion limit is
  never touched, a build that fails leaves no cache entry.
"""

from __future__ import annotations

import math
import sys

import numpy as np
import pytest
import symengine as se

import mobman
from mobman.benchmarks import general_robot
from mobman.model import codegen
from mobman.robots.spec import MAX_LINKS

pin = pytest.importorskip("pinocchio")

from test_urdf_pinocchio import assert_close, build_pinocchio, sym_crba, to_pin  # noqa: E402

CASES = {"general3-p1": (3, (1,)), "general6": (6, ()), "general6-p03": (6, (0, 3)), "general7-p6": (7, (6,))}


@pytest.fixture(scope="module")
def built():
    out = {}
    for name, (n, pri) in CASES.items():
        robot = general_robot(n, prismatic=pri)
        out[name] = (robot, mobman.Model(robot), *build_pinocchio(robot))
    return out


def _state(rng, robot, nv):
    q = rng.uniform(-math.pi, math.pi, nv)
    for i, link in enumerate(robot.links):
        if link.joint == "prismatic":
            q[3 + i] = rng.uniform(-0.3, 0.3)
    return q, rng.uniform(-2.0, 2.0, nv)


def _check(robot, mm, model, data, idx, n_states: int, seed: int) -> dict:
    """Every quantity of the model against Pinocchio; the worst relative errors."""
    nq, ne = robot.nq, robot.nq - 1
    wheels = model.nv > nq
    rng = np.random.default_rng(seed)
    fid = model.getFrameId("end_effector")
    worst: dict = {}

    def close(a, b, what):
        a, b = np.asarray(a, float), np.asarray(b, float)
        worst[what] = max(worst.get(what, 0.0), float(np.linalg.norm(a - b) / max(1.0, np.linalg.norm(b))))
        assert_close(a, b, 1e-12, f"{robot.name} {what}")

    hw = np.asarray(mm.wheel_map)
    for _ in range(n_states):
        qf, vf = _state(rng, robot, model.nv)
        q, qd = qf[:nq], vf[:nq]
        qp = to_pin(idx, qf)
        m_pin = sym_crba(model, data, qp)[np.ix_(idx, idx)]
        close(mm.mass_matrix(q), m_pin[:nq, :nq], "M")
        c_pin = pin.computeCoriolisMatrix(model, data, qp, to_pin(idx, np.r_[qd, np.zeros(model.nv - nq)]))
        c_pin = c_pin.copy()[np.ix_(idx, idx)][:nq, :nq]
        close(mm.coriolis_matrix(q, qd), c_pin, "C")
        g_pin = pin.computeGeneralizedGravity(model, data, qp).copy()[idx][:nq]
        close(mm.gravity(q), g_pin, "G")
        nle = pin.nonLinearEffects(model, data, qp, to_pin(idx, np.r_[qd, np.zeros(model.nv - nq)])).copy()[idx]
        close(mm.coriolis_matrix(q, qd) @ qd, nle[:nq] - g_pin, "C qd")
        pin.framesForwardKinematics(model, data, qp)
        close(mm.ee_position(q), data.oMf[fid].translation, "EE")
        # reduced: H depends on theta only, through cos and sin (first harmonic), so
        # dH/dtheta = (H(theta + pi/2) - H(theta - pi/2)) / 2 exactly; H_dot = dH/dtheta theta_dot
        eta, er, erd = rng.uniform(-1.0, 1.0, (3, ne))
        h = np.asarray(mm.constraint_basis(q))
        shift = np.zeros(nq)
        shift[2] = math.pi / 2
        hd = (mm.constraint_basis(q + shift) - mm.constraint_basis(q - shift)) / 2 * (h @ eta)[2]
        qdr = h @ eta
        m_q = m_pin[:nq, :nq]
        c_q = pin.computeCoriolisMatrix(model, data, qp, to_pin(idx, np.r_[qdr, np.zeros(model.nv - nq)]))
        c_q = c_q.copy()[np.ix_(idx, idx)][:nq, :nq]
        iw = robot.base.wheel_inertia
        mbar_want = h.T @ m_q @ h + iw * hw.T @ hw
        cbar_want = h.T @ (m_q @ hd + c_q @ h)
        gbar_want = h.T @ g_pin
        mbar, cbar, gbar = mm.reduced_dynamics(q, eta)
        close(mbar, mbar_want, "Mbar")
        close(cbar, cbar_want, "Cbar")
        close(gbar, gbar_want, "Gbar")
        p = mm.parameter_vector()
        close(mm.regressor(q, eta, er, erd) @ p, mbar_want @ erd + cbar_want @ er + gbar_want, "Y p")
        ym, yr = mm.momentum_regressor(q, eta)
        close(ym @ p, mbar_want @ eta, "Y_m p")
        close(yr @ p, gbar_want - cbar_want.T @ eta, "Y_r p")
        if wheels:
            assert m_pin[nq:, nq:] == pytest.approx(iw * np.eye(2), abs=1e-14)
    return worst


@pytest.mark.parametrize("name", sorted(CASES))
def test_general_geometry_against_pinocchio(built, name):
    robot, mm, model, data, idx = built[name]
    assert [link.joint for link in robot.links].count("prismatic") == len(CASES[name][1])
    worst = _check(robot, mm, model, data, idx, 25, 40)
    print(f"{name} worst relative errors:", {k: f"{v:.1e}" for k, v in worst.items()})


def test_longest_chain_against_pinocchio(tmp_path, monkeypatch):
    """MAX_LINKS links of general geometry, two of them prismatic, from a cold cache."""
    monkeypatch.setenv("MOBMAN_CACHE", str(tmp_path))
    robot = general_robot(MAX_LINKS, prismatic=(2, 7))
    mm = mobman.Model(robot)
    worst = _check(robot, mm, *build_pinocchio(robot), 4, 41)
    print(f"{MAX_LINKS} links worst relative errors:", {k: f"{v:.1e}" for k, v in worst.items()})
    for part in ("kin", "dyn", "regressor", "momentum", "basis"):
        text = codegen.module_path(mm.key, part).read_text()
        assert max(len(line) for line in text.splitlines()) < 20000, part


def test_prismatic_changes_the_model():
    """A prismatic joint is not a revolute one about the same axis (the key and M differ)."""
    a, b = general_robot(3), general_robot(3, prismatic=(1,))
    ma, mb = mobman.Model(a), mobman.Model(b)
    assert ma.key != mb.key
    q = np.full(a.nq, 0.3)
    assert np.max(np.abs(ma.mass_matrix(q) - mb.mass_matrix(q))) > 1e-3
    # the prismatic joint's coordinate moves the end effector along its world axis
    jac = mb.ee_jacobian(q)[:, 4]
    step = np.zeros(a.nq)
    step[4] = 1e-3
    np.testing.assert_allclose(mb.ee_position(q + step) - mb.ee_position(q), 1e-3 * jac, rtol=0, atol=1e-15)


# ------------------------------------------------------- compiled-path pieces
def _piece_function(block, bindings, targets, signature):
    """The emitted block as a plain Python function (what numba compiles)."""
    from mobman.fast.glue import _emit

    lines = _emit(block, bindings, targets, "t_")
    src = f"def f({signature}):\n" + "\n".join(lines) + "\n    return 0\n"
    ns = {"sin": math.sin, "cos": math.cos, "sqrt": math.sqrt}
    exec(compile(src, "<piece>", "exec"), ns)  # noqa: S102 - generated from the derivation only
    return ns["f"]


def _trig(q):
    nq = q.size
    return np.r_[np.sin(q), np.cos(q)], {"sq": lambda k: f"T[{k}]", "cq": lambda k: f"T[{nq + k}]"}


@pytest.mark.parametrize("velocities", ["wheels", "vw"])
def test_compiled_pieces_with_prismatic_joints(velocities):
    """plant_dyn, ctrl_invdyn, ctrl_regressor, ctrl_momentum and ctrl_task's blocks against the numeric model."""
    from mobman.fast import pieces as pc
    from mobman.fast.glue import _bind

    robot = general_robot(4, prismatic=(0, 2))
    mm = mobman.Model(robot, velocities=velocities)
    sm = mm.symbolic
    nq, ne = mm.nq, mm.n_eta
    p = mm.parameter_vector()
    rng = np.random.default_rng(5)
    dyn = pc.dyn_block(sm, pc.specialisation(sm, (), translate=False))
    _, trig = _trig(np.zeros(nq))
    f_dyn = _piece_function(dyn, _bind(dyn, q=lambda k: f"x[{k}]", e=lambda k: f"eta[{k}]", p=lambda k: f"p[{k}]",
                                       **trig), {"Mb": "Mb", "bias": "bias"}, "x, eta, T, p, Mb, bias")
    inv = pc.invdyn_block(sm, pc.specialisation(sm, (), translate=False))
    f_inv = _piece_function(inv, _bind(inv, q=lambda k: f"x[{k}]", e=lambda k: f"eta[{k}]", v=lambda k: f"v[{k}]",
                                       a=lambda k: f"a[{k}]", p=lambda k: f"p[{k}]", **trig), {"out": "out"},
                            "x, eta, T, v, a, p, out")
    pi = np.eye(mm.n_p)[:, :12] + 0.1 * np.eye(mm.n_p)[:, 12:24]
    reg = pc.reg_block(sm, pi, pc.specialisation(sm, (), translate=False))
    f_reg = _piece_function(reg, _bind(reg, q=lambda k: f"x[{k}]", e=lambda k: f"eta[{k}]", er=lambda k: f"v[{k}]",
                                       erd=lambda k: f"a[{k}]", **trig), {"Y": "Y"}, "x, eta, T, v, a, Y")
    mom = pc.mom_block(sm, pi, pc.specialisation(sm, (), translate=False))
    f_mom = _piece_function(mom, _bind(mom, q=lambda k: f"x[{k}]", e=lambda k: f"eta[{k}]", **trig),
                            {"Ym": "Ym", "Yr": "Yr"}, "x, eta, T, Ym, Yr")
    kin = pc.kin_block(sm, True, (0, 1, 2), pc.specialisation(sm, (), translate=False))
    f_kin = _piece_function(kin, _bind(kin, q=lambda k: f"x[{k}]", e=lambda k: f"eta[{k}]", tr=lambda k: f"x[{k}]",
                                       **trig), {"J": "J", "Jd": "Jd", "pe": "pe"}, "x, eta, T, J, Jd, pe")
    for _ in range(5):
        q = rng.uniform(-1.0, 1.0, nq)
        eta, v, a = rng.uniform(-1.0, 1.0, (3, ne))
        T, _ = _trig(q)
        mbar, cbar, gbar = mm.reduced_dynamics(q, eta)
        Mb, bias = np.zeros((ne, ne)), np.zeros(ne)
        f_dyn(q, eta, T, p, Mb, bias)
        assert_close(Mb, mbar, 1e-13, "plant_dyn Mbar")
        assert_close(bias, cbar @ eta + gbar, 1e-13, "plant_dyn bias")
        out = np.zeros(ne)
        f_inv(q, eta, T, v, a, p, out)
        assert_close(out, mbar @ a + cbar @ v + gbar, 1e-13, "ctrl_invdyn")
        Y = np.zeros((ne, pi.shape[1]))
        f_reg(q, eta, T, v, a, Y)
        assert_close(Y, mm.regressor(q, eta, v, a) @ pi, 1e-13, "ctrl_regressor")
        Ym, Yr = np.zeros((ne, pi.shape[1])), np.zeros((ne, pi.shape[1]))
        f_mom(q, eta, T, Ym, Yr)
        ym, yr = mm.momentum_regressor(q, eta)
        assert_close(Ym, ym @ pi, 1e-13, "ctrl_momentum Y_m")
        assert_close(Yr, yr @ pi, 1e-13, "ctrl_momentum Y_r")
        J, Jd, pe = np.zeros((5, ne)), np.zeros((5, ne)), np.zeros(3)
        f_kin(q, eta, T, J, Jd, pe)
        h = mm.constraint_basis(q)
        assert_close(J, np.vstack([h[:2], mm.task_jacobian(q)]), 1e-13, "ctrl_task J")
        assert_close(Jd, np.vstack([mm.constraint_basis_dot(q, eta)[:2], mm.task_jacobian_dot(q, eta)]), 1e-13,
                     "ctrl_task Jd")
        assert_close(pe, mm.ee_position(q), 1e-13, "ctrl_task pe")


# ------------------------------------------------------------ code generation
def test_long_sum_compiles_without_touching_the_recursion_limit(monkeypatch):
    """4,000 terms in one entry (a sum of about 3,000 did not compile before, at the default limit)."""
    x = se.symbols("x0:5")
    terms = [(k % 7 + 1) * x[k % 5] ** (k % 3 + 1) * se.cos(x[(k + 1) % 5] * (k + 1)) for k in range(4000)]
    big = se.Add(*terms)
    assert len(big.args) > 10 * codegen.MAX_TERMS
    calls = []
    monkeypatch.setattr(sys, "setrecursionlimit", lambda n: calls.append(n))
    src = codegen.generate_function("f", [("x", list(x))], [], [codegen.Output("out", (2,), [big, big * x[0]])],
                                    "test")
    codegen.check_source(src, codegen.cache_dir() / "none.py")
    ns = {}
    exec(compile(src, "<big>", "exec"), {"np": np, "sin": math.sin, "cos": math.cos, "sqrt": math.sqrt}, ns)  # noqa: S102
    xv = np.array([0.3, -0.2, 0.5, 0.1, -0.4])
    want = sum((k % 7 + 1) * xv[k % 5] ** (k % 3 + 1) * math.cos(xv[(k + 1) % 5] * (k + 1)) for k in range(4000))
    got = ns["f"](xv)
    assert got[0] == pytest.approx(want, rel=1e-12)
    assert got[1] == pytest.approx(want * xv[0], rel=1e-12)
    assert not calls


def test_model_build_never_touches_the_recursion_limit(tmp_path, monkeypatch):
    monkeypatch.setenv("MOBMAN_CACHE", str(tmp_path))
    calls = []
    monkeypatch.setattr(sys, "setrecursionlimit", lambda n: calls.append(n))
    mm = mobman.Model(general_robot(5, prismatic=(3,)))
    q = np.zeros(mm.nq)
    e = np.ones(mm.n_eta)
    mm.regressor(q, e, e, e)
    mm.momentum_regressor(q, e)
    assert not calls


def test_failed_build_leaves_no_cache_entry(tmp_path, monkeypatch):
    from mobman.model import model as model_mod

    monkeypatch.setenv("MOBMAN_CACHE", str(tmp_path))
    robot = general_robot(2)
    real = model_mod._sources

    def broken(sm, part):
        return ["def mass_matrix(q, p:\n    return 0\n"] if part == "dyn" else real(sm, part)

    monkeypatch.setattr(model_mod, "_sources", broken)
    with pytest.raises(ImportError, match="does not compile .*nothing was written to the cache"):
        mobman.Model(robot)
    key = model_mod._geometry_key(robot, "wheels")
    assert not codegen.module_path(key, "dyn").exists()
    assert not [p for p in tmp_path.rglob("*") if p.is_file() and p.name.startswith(("dyn", "."))]
    monkeypatch.setattr(model_mod, "_sources", real)
    mm = mobman.Model(robot)                      # the next build generates it
    assert codegen.module_path(key, "dyn").exists()
    assert mm.mass_matrix(np.zeros(mm.nq)).shape == (mm.nq, mm.nq)


@pytest.mark.slow
@pytest.mark.parametrize("kind", ["adaptive", "known"])
def test_compiled_loop_with_prismatic_joints(kind):
    """A compiled closed loop on a robot with a prismatic joint against the Python path, per call
    (one loop compiled per kind: about 10-20 s each on a cold cache)."""
    pytest.importorskip("numba")
    from mobman import fast
    from mobman.control import AdaptiveController, BacksteppingKinematic, KnownParameterController
    from mobman.reference import Reference
    from mobman.sim.simulate import closed_loop_rhs

    plant = mobman.Model(general_robot(3, prismatic=(1,)))
    q0 = np.zeros(plant.nq)
    p0 = plant.ee_position(q0)
    ref = Reference(x_dot="0.1", y_dot="0.05*sin(t)", ee_x=f"{float(p0[0])!r} + 0.1*t",
                    ee_y=f"{float(p0[1])!r} + 0.05*sin(t)", ee_z=f"{float(p0[2])!r} + 0.02*sin(t)")
    kin = BacksteppingKinematic(plant, rows=("x_dot", "y_dot", "x", "y", "z"), inverse="dls", damping=0.1, gain=2.0)
    if kind == "adaptive":
        ctrl = AdaptiveController(plant, kin, K1=50.0, Gamma=5.0, parameter_set="minimal")
    else:
        ctrl = KnownParameterController(plant.with_parameters(plant.parameter_vector() * 1.1), kin, K1=30.0)
    loop = fast.get_loop(plant, ctrl, ref)
    assert loop is not None
    rhs = closed_loop_rhs(plant, ctrl, ref)
    rng = np.random.default_rng(9)
    nz = ctrl.initial_state().size
    worst = 0.0
    for _ in range(20):
        x = np.concatenate([rng.uniform(-0.5, 0.5, plant.nq), rng.uniform(-1.0, 1.0, plant.n_eta),
                            rng.uniform(0.0, 1.0, nz)])
        t = float(rng.uniform(0.0, 5.0))
        a, b = loop.rhs(t, x), rhs(t, x)
        worst = max(worst, float(np.max(np.abs(a - b)) / max(np.max(np.abs(b)), 1e-300)))
    assert worst <= 1e-11, worst
