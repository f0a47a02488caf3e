"""Model / Simulator / State: shapes, layout, single vs batched vs stepped, physics, errors."""

import numpy as np
import pytest

import flexarm
from conftest import URDF


@pytest.fixture(scope="module")
def model():
    return flexarm.Model.from_urdf(URDF)


@pytest.fixture(scope="module")
def sim(model):
    return flexarm.Simulator(model, coupling="full", integrator="rk4", dt=1e-4)


def test_model_facts(model):
    assert model.n_links == 2 and model.n_motors == 2 and model.n_modes == 0
    assert len(model.joint_names) == 2
    assert model.moving_mass_kg > 0.0


def test_rollout_shapes_and_time(sim):
    T = 2000
    tr = sim.rollout(sim.rest_state(), np.tile([0.3, 0.1], (T, 1)))
    assert tr["t"].shape == (T + 1,)
    for k in ("q", "theta", "qd", "thetad"):
        assert tr[k].shape == (T + 1, 2), k
    assert tr["x"].shape == (T + 1, 4) and tr["v"].shape == (T + 1, 4)
    assert tr["stable"] is True and tr["steps"] == T
    # t accumulates dt per step: k·dt up to rounding.
    np.testing.assert_allclose(tr["t"], np.arange(T + 1) * 1e-4, rtol=0, atol=1e-12)
    # Layout x = [q; θ]: the named blocks are the columns of x.
    assert np.array_equal(tr["q"], tr["x"][:, :2])
    assert np.array_equal(tr["theta"], tr["x"][:, 2:])
    assert np.array_equal(tr["thetad"], tr["v"][:, 2:])
    # Row 0 is the initial state; the shoulder's positive torque turns its motor forward.
    assert np.all(tr["q"][0] == 0.0) and tr["theta"][-1, 0] > 0.0
    # final_state continues where the rows end.
    fs = tr["final_state"]
    assert np.array_equal(fs.x, tr["x"][-1]) and fs.t == tr["t"][-1]


def test_rollout_equals_stepping(sim):
    """The rollout's rows are the states sim.step reaches, bit for bit."""
    rng = np.random.default_rng(3)
    taus = rng.uniform(-0.5, 0.5, (300, 2))
    s0 = sim.rest_state()
    s0.q = [0.2, -0.1]
    tr = sim.rollout(s0, taus)
    s = s0.copy()
    for k in range(300):
        sim.step(s, taus[k])
        assert np.array_equal(s.x, tr["x"][k + 1]), k
        assert np.array_equal(s.v, tr["v"][k + 1]), k
    assert s.t == tr["t"][-1]
    # s0 itself was not advanced.
    assert s0.t == 0.0


def test_batched_bit_identical_to_single(sim):
    N, T = 5, 1500
    rng = np.random.default_rng(11)
    taus = rng.uniform(-0.4, 0.4, (N, T, 2))
    states = []
    for i in range(N):
        s = sim.rest_state()
        s.q = rng.uniform(-0.3, 0.3, 2)
        s.thetad = rng.uniform(-1.0, 1.0, 2)
        states.append(s)
    many = sim.rollout(states, taus)
    assert many["t"].shape == (N, T + 1)
    assert many["q"].shape == (N, T + 1, 2)
    assert many["stable"].shape == (N,) and many["stable"].all()
    for i in range(N):
        one = sim.rollout(states[i], taus[i])
        for k in ("t", "q", "theta", "qd", "thetad", "x", "v", "tau_friction"):
            assert np.array_equal(many[k][i], one[k]), (i, k)
    # One state broadcast over (N, T, m).
    b = sim.rollout(states[0], taus)
    assert np.array_equal(b["x"][2], sim.rollout(states[0], taus[2])["x"])


def test_energy_conserved_without_friction(model):
    """app.II has no friction and no damping: unforced from a displaced state, T + V stays
    constant (RK4 at dt = 1e-4 s over 0.5 s) while the arm swings."""
    for coupling in ("reduced", "full"):
        sim = flexarm.Simulator(model, coupling=coupling, integrator="rk4", dt=1e-4)
        s = sim.rest_state()
        s.q = [0.4, -0.3]
        s.theta = [0.1, 0.2]
        e0 = sim.energy(s)
        tr = sim.rollout(s, np.zeros((5000, 2)))
        assert np.ptp(tr["q"][:, 0]) > 1e-2  # it moved
        e1 = sim.energy(tr["final_state"])
        assert abs(e1 - e0) <= 1e-7 * abs(e0), (coupling, e0, e1)


def test_friction_dissipates():
    """trlfj (LuGre joints): unforced, the energy at the end is below the start's."""
    model = flexarm.Model.from_urdf(URDF.parent / "trlfj.urdf")
    sim = flexarm.Simulator(model, coupling="full", integrator="rk4", dt=1e-4)
    s = sim.rest_state()
    s.q = [0.4, -0.3]
    e0 = sim.energy(s)
    tr = sim.rollout(s, np.zeros((5000, 2)))
    assert tr["stable"]
    assert np.any(tr["tau_friction"] != 0.0)
    assert sim.energy(tr["final_state"]) < e0


def test_state_setters_check_lengths(sim):
    s = sim.rest_state()
    s.qd = np.array([1.0, 2.0])
    assert list(s.v) == [1.0, 2.0, 0.0, 0.0]
    with pytest.raises(flexarm.Error, match="q: 3 values given, the model has 2"):
        s.q = [1.0, 2.0, 3.0]


def test_errors_are_flexarm_errors(tmp_path, model):
    assert issubclass(flexarm.Error, ValueError)
    with pytest.raises(flexarm.Error, match="coupling 'fancy'"):
        flexarm.Simulator(model, coupling="fancy")
    with pytest.raises(flexarm.Error, match="integrator 'euler'"):
        flexarm.Simulator(model, integrator="euler")
    with pytest.raises(flexarm.Error, match="dt = -1"):
        flexarm.Simulator(model, dt=-1.0)
    missing = tmp_path / "nope.urdf"
    with pytest.raises(flexarm.Error, match="nope.urdf"):
        flexarm.Model.from_urdf(missing)
    bad = tmp_path / "bad.urdf"
    bad.write_text("<robot name='r'><link name='a'></robot>")
    with pytest.raises(flexarm.Error, match="bad.urdf"):
        flexarm.Model.from_urdf(bad)
    sim = flexarm.Simulator(model)
    with pytest.raises(flexarm.Error, match=r"expected \(T, 2\)"):
        sim.rollout(sim.rest_state(), np.zeros((10, 3)))
    with pytest.raises(flexarm.Error, match=r"expected \(2, T, 2\)"):
        sim.rollout([sim.rest_state()] * 2, np.zeros((3, 10, 2)))
    with pytest.raises(flexarm.Error, match="tau: 1 torques"):
        sim.step(sim.rest_state(), [1.0])
