"""ROS-free tests of the 2-DOF arm model and the RK4 integrator."""

from __future__ import annotations

import numpy as np
import pytest

from delay_plant import arm2dof
from delay_plant.errors import ModelError
from delay_plant.integrator import rk4_step
from delay_plant.models import make_model
from delay_plant.plant import PlantStepper, period_ns_from_rate

P = arm2dof.Arm2DofParams()
RNG = np.random.default_rng(7)
STATES = [RNG.uniform(-np.pi, np.pi, 2) for _ in range(25)]
VELOCITIES = [RNG.uniform(-3, 3, 2) for _ in range(25)]


@pytest.mark.parametrize('variant,fill', [('3d', 'isotropic'), ('3d', 'zz'), ('planar', 'isotropic')])
def test_mass_matrix_equals_jt_d_j(variant, fill) -> None:
    d = arm2dof.nonminimal_inertia(P, variant=variant, inertia_fill=fill)
    for q in STATES:
        j = arm2dof.nonminimal_jacobian(P, q, variant=variant)
        np.testing.assert_allclose(j.T @ d @ j, arm2dof.mass_matrix(P, q), rtol=0, atol=1e-12)


@pytest.mark.parametrize('variant', ['3d', 'planar'])
def test_gravity_equals_jt_gc(variant) -> None:
    gc = arm2dof.nonminimal_gravity(P, variant=variant)
    for q in STATES:
        j = arm2dof.nonminimal_jacobian(P, q, variant=variant)
        np.testing.assert_allclose(j.T @ gc, arm2dof.gravity_torque(P, q), rtol=0, atol=1e-12)


@pytest.mark.parametrize('variant', ['3d', 'planar'])
def test_coriolis_equals_jt_d_jdot(variant) -> None:
    d = arm2dof.nonminimal_inertia(P, variant=variant)
    for q, qd in zip(STATES, VELOCITIES):
        j = arm2dof.nonminimal_jacobian(P, q, variant=variant)
        jdot = arm2dof.nonminimal_jacobian_dot(P, q, qd, variant=variant)
        np.testing.assert_allclose(j.T @ d @ jdot @ qd, arm2dof.coriolis_matrix(P, q, qd) @ qd,
                                   rtol=0, atol=1e-12)


def test_jacobian_dot_is_the_time_derivative() -> None:
    q, qd = STATES[0], VELOCITIES[0]
    h = 1e-6
    numeric = (arm2dof.nonminimal_jacobian(P, q + h * qd)
               - arm2dof.nonminimal_jacobian(P, q - h * qd)) / (2 * h)
    np.testing.assert_allclose(arm2dof.nonminimal_jacobian_dot(P, q, qd), numeric, atol=1e-8)


def test_jacobian_maps_joint_rates_to_com_velocities() -> None:
    q, qd = STATES[1], VELOCITIES[1]
    h = 1e-6
    pdot = (arm2dof.com_positions(P, q + h * qd) - arm2dof.com_positions(P, q - h * qd)) / (2 * h)
    v = arm2dof.nonminimal_jacobian(P, q) @ qd
    np.testing.assert_allclose(v[:6], pdot.reshape(-1), atol=1e-8)
    np.testing.assert_allclose(v[8], qd[0])
    np.testing.assert_allclose(v[11], qd[0] + qd[1])


def test_paper_initial_conditions_put_the_centres_of_mass_on_the_x_axis() -> None:
    p = arm2dof.com_positions(P, [0.0, 0.0])
    np.testing.assert_allclose(p, [[0.19, 0, 0], [0.57, 0, 0]], atol=1e-15)


def test_gravity_points_down_in_the_vertical_plane() -> None:
    # q = 0: both links along +x, gravity pulls them down -> positive holding torque.
    g = arm2dof.gravity_torque(P, [0.0, 0.0])
    np.testing.assert_allclose(g, [(2.24 * 0.19 + 1.0 * 0.38) * 9.81 + 0.19 * 9.81, 0.19 * 9.81])
    np.testing.assert_allclose(arm2dof.gravity_torque(P, [np.pi / 2, 0.0]), [0, 0], atol=1e-12)


def test_christoffel_property_mdot_minus_2c_is_skew() -> None:
    for q, qd in zip(STATES, VELOCITIES):
        h = 1e-6
        mdot = (arm2dof.mass_matrix(P, q + h * qd) - arm2dof.mass_matrix(P, q - h * qd)) / (2 * h)
        n = mdot - 2 * arm2dof.coriolis_matrix(P, q, qd)
        np.testing.assert_allclose(n, -n.T, atol=1e-8)


def test_forward_and_inverse_dynamics_agree() -> None:
    for q, qd in zip(STATES, VELOCITIES):
        qdd = RNG.normal(size=2)
        tau = arm2dof.inverse_dynamics(P, q, qd, qdd)
        np.testing.assert_allclose(arm2dof.forward_dynamics(P, q, qd, tau), qdd, atol=1e-12)


def test_energy_is_conserved_without_input() -> None:
    model = make_model('arm2dof')
    x = np.array([0.3, -0.8, 1.0, -2.0])
    e0 = arm2dof.total_energy(P, x)
    u = np.zeros(2)
    energies = []
    for k in range(10000):  # 10 s at 1 kHz
        x = rk4_step(model.derivative, k * 1e-3, x, u, 1e-3)
        energies.append(arm2dof.total_energy(P, x))
    drift = np.max(np.abs(np.asarray(energies) - e0))
    assert drift < 1e-7 * max(1.0, abs(e0)), drift
    assert np.ptp(x[:2]) > 0 and abs(x[2]) + abs(x[3]) > 0.1  # it really moved


def test_rk4_is_fourth_order() -> None:
    def f(t, x, u):
        return np.array([x[1], -x[0] + u[0]])
    exact = np.array([np.cos(1.0), -np.sin(1.0)])
    errors = []
    for steps in (10, 20):
        x = np.array([1.0, 0.0])
        for k in range(steps):
            x = rk4_step(f, k / steps, x, np.zeros(1), 1.0 / steps)
        errors.append(np.linalg.norm(x - exact))
    assert 14.0 < errors[0] / errors[1] < 18.0


def test_substeps_equal_smaller_periods() -> None:
    model = make_model('arm2dof')
    x0 = np.array([0.1, 0.2, 0.3, 0.4])
    tau = np.array([1.0, -0.5])
    one = rk4_step(model.derivative, 0.0, x0, tau, 2e-3, substeps=2)
    two = rk4_step(model.derivative, 1e-3, rk4_step(model.derivative, 0.0, x0, tau, 1e-3), tau, 1e-3)
    np.testing.assert_allclose(one, two, rtol=0, atol=1e-15)


def test_stepper_saturates_and_rejects_bad_effort() -> None:
    stepper = PlantStepper.create(make_model('arm2dof'), rate_hz=1000.0, effort_limit=[5.0, 2.0])
    np.testing.assert_array_equal(stepper.saturate([10.0, -10.0]), [5.0, -2.0])
    with pytest.raises(ValueError, match='finite'):
        stepper.saturate([np.nan, 0.0])
    with pytest.raises(ValueError, match='2 entries'):
        stepper.saturate([1.0])


def test_bad_parameters_name_themselves() -> None:
    with pytest.raises(ModelError, match='m1'):
        arm2dof.Arm2DofParams(m1=-1.0)
    with pytest.raises(ModelError, match='rate_hz'):
        period_ns_from_rate(0.0)
    with pytest.raises(ModelError, match='not a whole number'):
        period_ns_from_rate(3.0)
    with pytest.raises(ModelError, match='unknown model'):
        make_model('arm7dof')


def test_fast_state_derivative_equals_the_array_form() -> None:
    for q, qd in zip(STATES, VELOCITIES):
        tau = RNG.normal(size=2) * 5
        x = np.concatenate((q, qd))
        expected = np.concatenate((qd, arm2dof.forward_dynamics(P, q, qd, tau)))
        np.testing.assert_allclose(arm2dof.state_derivative(P, x, tau), expected, rtol=1e-12,
                                   atol=1e-12)
    odd = arm2dof.Arm2DofParams(g0=(1.5, 9.81, 0.0), m2=3.0)
    x = np.array([0.4, 1.1, -0.3, 0.8])
    tau = np.array([2.0, -1.0])
    np.testing.assert_allclose(arm2dof.state_derivative(odd, x, tau)[2:],
                               arm2dof.forward_dynamics(odd, x[:2], x[2:], tau), rtol=1e-12)


def test_scalar_inverse_dynamics_equals_the_matrix_form() -> None:
    for q, qd in zip(STATES, VELOCITIES):
        qdd = RNG.normal(size=2)
        expected = arm2dof.mass_matrix(P, q) @ qdd + arm2dof.coriolis_matrix(P, q, qd) @ qd + \
            arm2dof.gravity_torque(P, q)
        np.testing.assert_allclose(arm2dof.inverse_dynamics(P, q, qd, qdd), expected,
                                   rtol=1e-13, atol=1e-12)


def test_scalar_rk4_path_equals_the_array_path() -> None:
    model = make_model('arm2dof')
    x0 = np.array([0.1, -0.7, 0.3, 2.0])
    tau = np.array([3.0, -1.5])
    fast = rk4_step(model.derivative, 0.2, x0, tau, 1e-3, substeps=3, scalar=True)
    slow = rk4_step(model.derivative, 0.2, x0, tau, 1e-3, substeps=3)
    np.testing.assert_allclose(fast, slow, rtol=0, atol=1e-15)
