"""DC-motor joints of Gomez eq. (2): Table 1 constants, the PlantModel, error dynamics, feedforward."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from delay_plant import models
from delay_plant.errors import ModelError
from delay_plant.motor_joints import (
    LOAD_TORQUES,
    PUMA_GAINS,
    PUMA_JOINTS,
    LoadTorque,
    MotorJointParams,
    MotorJointsPlant,
    disturbance_bound,
    error_dynamics_coefficients,
    error_dynamics_matrices,
    feedforward_voltage,
    load_torque,
    make_motor_joints,
)


def test_table1_values() -> None:
    # Table 1 of the paper, as printed (J kg m^2, B N m s/rad, K "Nm/A" used as N m/V, r).
    j1, j2 = PUMA_JOINTS
    assert (j1.J_m, j1.B_m, j1.K_m, j1.r) == (1.1407, 3.45, 23.125, 0.01597)
    assert (j2.J_m, j2.B_m, j2.K_m, j2.r) == (4.7142, 8.53, 23.125, 0.0093)
    # Plausibility of the extraction: the PUMA 560 gear ratios are 62.6 and 107.8.
    assert 1.0 / j1.r == pytest.approx(62.6, rel=1e-3)
    assert 1.0 / j2.r == pytest.approx(107.8, rel=3e-3)
    assert PUMA_GAINS == ((3.0, 2.0), (215.0, 53.0))


def test_load_torques() -> None:
    assert set(LOAD_TORQUES) == {'zero', 'sin10'}
    np.testing.assert_array_equal(load_torque('zero')(1.3, 2), [0.0, 0.0])
    np.testing.assert_allclose(load_torque('sin10')(0.3, 2), np.sin(3.0) * np.ones(2))
    assert load_torque('sin10').bound == 1.0
    with pytest.raises(ModelError, match='disturbance'):
        load_torque('chirp')
    with pytest.raises(ModelError, match='amplitude'):
        LoadTorque(amplitude=float('nan'))


def test_params_validation() -> None:
    with pytest.raises(ModelError, match='J_m'):
        MotorJointParams(J_m=0.0, B_m=1.0, K_m=1.0, r=0.1)
    with pytest.raises(ModelError, match='parameter r must'):
        MotorJointParams(J_m=1.0, B_m=1.0, K_m=1.0, r=-0.1)
    with pytest.raises(ModelError, match='B_m'):
        MotorJointParams(J_m=1.0, B_m=float('inf'), K_m=1.0, r=0.1)


def test_plant_follows_equation_2() -> None:
    plant = make_motor_joints({'disturbance': 'sin10'})
    assert plant.name == 'motor_joints'
    assert plant.joint_names == ('joint1', 'joint2')
    x = np.array([0.1, -0.2, 0.5, -0.7])
    u = np.array([2.0, -3.0])
    t = 0.37
    xdot = plant.derivative(t, x, u)
    tau = np.sin(10.0 * t)
    for i, j in enumerate(PUMA_JOINTS):
        qdd = (j.r * j.K_m * u[i] - j.r ** 2 * tau - j.B_m * x[2 + i]) / j.J_m
        assert xdot[i] == x[2 + i]
        assert xdot[2 + i] == pytest.approx(qdd, rel=1e-14)
    with pytest.raises(ModelError, match='x must have shape'):
        plant.derivative(0.0, np.zeros(3), u)
    with pytest.raises(ModelError, match='u must have shape'):
        plant.derivative(0.0, x, np.zeros(3))


def test_factory_through_make_model(monkeypatch: pytest.MonkeyPatch) -> None:
    # models.py is not edited here; register the factory for this test only.
    monkeypatch.setitem(models.MODEL_FACTORIES, 'motor_joints', make_motor_joints)
    plant = models.make_model('motor_joints', {'B_m': 0.0, 'disturbance': 'zero'})
    assert isinstance(plant, MotorJointsPlant)
    assert [j.B_m for j in plant.joints] == [0.0, 0.0]
    assert [j.J_m for j in plant.joints] == [1.1407, 4.7142]


def test_factory_overrides() -> None:
    three = make_motor_joints({'J_m': [1.0, 2.0, 3.0], 'B_m': 0.5, 'K_m': 1.0, 'r': [0.1, 0.2, 0.3]})
    assert three.joint_names == ('joint1', 'joint2', 'joint3')
    assert [j.r for j in three.joints] == [0.1, 0.2, 0.3]
    custom = make_motor_joints({'disturbance': 'sin10', 'disturbance_amplitude': 2.0})
    assert custom.load == LoadTorque(amplitude=2.0, omega=10.0)
    with pytest.raises(ModelError, match='unknown motor_joints parameter'):
        make_motor_joints({'Jm': 1.0})
    with pytest.raises(ModelError, match='needs'):
        make_motor_joints({'J_m': [1.0, 2.0, 3.0]})
    with pytest.raises(ModelError, match='one length'):
        make_motor_joints({'J_m': [1.0, 2.0, 3.0], 'B_m': [1.0] * 4, 'K_m': 1.0, 'r': 0.1})
    with pytest.raises(ModelError, match='numeric'):
        make_motor_joints({'J_m': 'heavy'})
    with pytest.raises(ModelError, match='unknown disturbance'):
        make_motor_joints({'disturbance': 'sin5'})


def test_error_dynamics_coefficients_by_hand() -> None:
    a1, a2, b1 = error_dynamics_coefficients(PUMA_JOINTS[0])
    assert a1 == 0.0
    assert a2 == pytest.approx(-3.45 / 1.1407, rel=1e-14)       # -3.02446...
    assert b1 == pytest.approx(-0.01597 * 23.125 / 1.1407, rel=1e-14)  # -0.323754...
    assert a2 == pytest.approx(-3.024458666, abs=1e-8)
    assert b1 == pytest.approx(-0.3237540545, abs=1e-9)
    A, B, G = error_dynamics_matrices(PUMA_JOINTS[1])
    np.testing.assert_allclose(A, [[0.0, 1.0], [0.0, -8.53 / 4.7142]])
    np.testing.assert_allclose(B, [[0.0], [-0.0093 * 23.125 / 4.7142]])
    np.testing.assert_allclose(G, [[0.0], [0.0093 ** 2 / 4.7142]])
    assert disturbance_bound(PUMA_JOINTS[0], 1.0) == pytest.approx(0.01597 ** 2 / 1.1407)
    with pytest.raises(ModelError, match='tau_bound'):
        disturbance_bound(PUMA_JOINTS[0], -1.0)


def test_error_dynamics_identity_at_random_points() -> None:
    """With v = u_pr + u: e'' = a2 e' + b1 u + (r^2/J) tau exactly (Sec. 3, eq. (3))."""
    rng = np.random.default_rng(4)
    plant = make_motor_joints({'disturbance': 'sin10'})
    for _ in range(20):
        q, qd, q_d, qd_d, qdd_d, u = (rng.normal(size=2) for _ in range(6))
        t = float(rng.uniform(0, 5))
        v = feedforward_voltage(plant.joints, q_d, qd_d, qdd_d) + u
        qdd = plant.derivative(t, np.concatenate((q, qd)), v)[2:]
        e_dd = qdd_d - qdd
        for i, j in enumerate(plant.joints):
            _, a2, b1 = error_dynamics_coefficients(j)
            expected = a2 * (qd_d[i] - qd[i]) + b1 * u[i] + j.r ** 2 / j.J_m * np.sin(10 * t)
            assert e_dd[i] == pytest.approx(expected, rel=1e-10, abs=1e-12)


def test_feedforward_tracks_exactly_without_disturbance() -> None:
    plant = make_motor_joints({})

    def ref(t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        w = np.array([1.0, 2.0])
        return np.sin(w * t), w * np.cos(w * t), -w ** 2 * np.sin(w * t)

    def f(t: float, x: np.ndarray) -> np.ndarray:
        q_d, qd_d, qdd_d = ref(t)
        return plant.derivative(t, x, feedforward_voltage(plant.joints, q_d, qd_d, qdd_d))

    q0, qd0, _ = ref(0.0)
    sol = solve_ivp(f, (0.0, 3.0), np.concatenate((q0, qd0)), rtol=1e-11, atol=1e-12,
                    dense_output=True)
    for t in np.linspace(0.0, 3.0, 7):
        np.testing.assert_allclose(sol.sol(t)[:2], ref(t)[0], atol=1e-8)
    with pytest.raises(ModelError, match='qd_d'):
        feedforward_voltage(plant.joints, np.zeros(2), np.zeros(3), np.zeros(2))
