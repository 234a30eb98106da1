"""ROS-free tests of the computed-torque law and the offline simulator."""

from __future__ import annotations

import numpy as np
import pytest

from delay_controller.errors import LawError
from delay_controller.laws.base import Measurement
from delay_controller.references import bahrami_reference
from delay_controller.registry import make_law
from delay_plant import arm2dof
from delay_plant.models import make_model
from delay_tools.loop.scenario import Scenario
from delay_tools.loop.simulator import simulate

P = arm2dof.Arm2DofParams()


def test_computed_torque_formula_by_hand() -> None:
    law = make_law('computed_torque', make_model('arm2dof'), {'kp': [16.0, 9.0], 'kd': [8.0, 6.0]})
    q, qd = np.array([0.2, -0.4]), np.array([0.5, 0.1])
    now_ns = 1_500_000_000
    cmd = law.step(now_ns, Measurement(now_ns - 100_000_000, q, qd))
    ref = bahrami_reference(1.5)
    qdd = ref.acceleration + np.array([8.0, 6.0]) * (ref.velocity - qd) + \
        np.array([16.0, 9.0]) * (ref.position - q)
    tau = arm2dof.mass_matrix(P, q) @ qdd + arm2dof.coriolis_matrix(P, q, qd) @ qd + \
        arm2dof.gravity_torque(P, q)
    np.testing.assert_allclose(cmd.effort, tau, rtol=1e-14)
    np.testing.assert_allclose(cmd.reference.position, [np.sin(1.5), np.cos(3.0)])


def test_stamp_convention_compares_with_the_reference_at_the_measurement_stamp() -> None:
    law = make_law('computed_torque', make_model('arm2dof'), {'reference_time': 'stamp'})
    ref = bahrami_reference(1.4)
    cmd = law.step(1_500_000_000, Measurement(1_400_000_000, ref.position, ref.velocity))
    expected = arm2dof.inverse_dynamics(P, ref.position, ref.velocity,
                                        bahrami_reference(1.5).acceleration)
    np.testing.assert_allclose(cmd.effort, expected, rtol=1e-14)


def test_bad_law_parameters_are_named() -> None:
    with pytest.raises(LawError, match='kp'):
        make_law('computed_torque', make_model('arm2dof'), {'kp': [1.0, 2.0, 3.0]})
    with pytest.raises(LawError, match='reference_time'):
        make_law('computed_torque', make_model('arm2dof'), {'reference_time': 'later'})
    with pytest.raises(LawError, match='unknown controller'):
        make_law('magic', make_model('arm2dof'))


def test_no_delay_and_matching_start_tracks_up_to_the_hold_error() -> None:
    # The torque is held over each period while qdd_r moves: the residual is O(period).
    ref0 = bahrami_reference(0.0)
    errors = []
    for rate in (500.0, 1000.0):
        result = simulate(Scenario(duration=1.0, delay=0.0, rate_hz=rate,
                                   initial_position=tuple(ref0.position),
                                   initial_velocity=tuple(ref0.velocity), effort_limit=(1e6, 1e6)))
        errors.append(np.max(np.abs(result.tracking_error)))
    assert errors[1] < 1e-3
    assert 1.6 < errors[0] / errors[1] < 2.4  # first order in the period


def test_default_experiment_tracks_at_d_0_1_and_fails_at_0_25() -> None:
    ok = simulate(Scenario(duration=10.0, delay=0.1))
    err = ok.tracking_error
    last = err[-2000:]  # last 2 s
    assert np.max(np.abs(last)) < 0.35  # bounded steady error of the delay-unaware law
    assert np.max(np.abs(err[-2000:, 0])) < 0.15
    bad = simulate(Scenario(duration=10.0, delay=0.25))
    assert np.max(np.abs(bad.tracking_error[-2000:])) > 1.0


def test_simulator_reports_the_delayed_stamps() -> None:
    result = simulate(Scenario(duration=0.3, delay=0.1))
    expected = np.maximum(result.stamp_ns - 100_000_000, 0)
    np.testing.assert_array_equal(result.delayed_stamp_ns, expected)
