"""Tests of delay_controller.laws.lmi_nonminimal and laws.predictor: law (7)-(8) of Bahrami & Namvar."""

from __future__ import annotations

import time

import numpy as np
import pytest

from delay_controller.errors import LawError
from delay_controller.laws.base import Measurement
from delay_controller.laws.lmi_nonminimal import generalized_position
from delay_controller.references import bahrami_reference
from delay_controller.registry import make_nonminimal_law, make_predictor_law
from delay_plant import arm2dof
from delay_plant.integrator import rk4_step
from delay_plant.models import Arm2DofPlant
from delay_plant.plant import PlantStepper
from delay_tools.loop.delay_line import DelayLine

P = arm2dof.Arm2DofParams()


@pytest.mark.parametrize('variant', ['planar', '3d'])
def test_zero_gain_is_inverse_dynamics_at_the_reference(variant):
    m = 6 if variant == 'planar' else 12
    law = make_nonminimal_law(Arm2DofPlant(), {'K': np.zeros((m, 2 * m)).tolist(),
                                               'variant': variant})
    for t in (0.0, 0.37, 1.9, 4.2):
        ref = bahrami_reference(t)
        t_ns = int(round(t * 1e9))
        cmd = law.step(t_ns, Measurement(t_ns, ref.position, ref.velocity))
        expected = arm2dof.mass_matrix(P, ref.position) @ ref.acceleration + \
            arm2dof.coriolis_matrix(P, ref.position, ref.velocity) @ ref.velocity + \
            arm2dof.gravity_torque(P, ref.position)
        np.testing.assert_allclose(cmd.effort, expected, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(
            cmd.effort, arm2dof.inverse_dynamics(P, ref.position, ref.velocity, ref.acceleration),
            rtol=1e-12, atol=1e-12)


def test_error_uses_the_measurement_stamp_and_pi_is_an_integral_of_v():
    law = make_nonminimal_law(Arm2DofPlant(), {})
    # A measurement exactly on the reference at its own stamp has zero error, whatever 'now' is.
    s = 0.8
    ref = bahrami_reference(s)
    meas = Measurement(int(s * 1e9), ref.position, ref.velocity)
    np.testing.assert_allclose(law.error(meas), 0.0, atol=1e-15)
    # d pi / dt = J(q) qd (finite difference along the reference).
    for variant in ('planar', '3d'):
        h = 1e-6
        dpi = (generalized_position(P, bahrami_reference(s + h).position, variant=variant) -
               generalized_position(P, bahrami_reference(s - h).position, variant=variant)) / (2 * h)
        v = arm2dof.nonminimal_jacobian(P, ref.position, variant=variant) @ ref.velocity
        np.testing.assert_allclose(dpi, v, atol=1e-8)


def test_gain_matrix_forms_and_errors():
    law = make_nonminimal_law(Arm2DofPlant(), {'K': list(range(72))})
    assert law.K.shape == (6, 12) and law.K[1, 0] == 12.0
    law = make_nonminimal_law(Arm2DofPlant(), {'K': [-16.0, -8.0], 'variant': '3d'})
    assert law.K.shape == (12, 24) and law.K[3, 3] == -16.0 and law.K[3, 15] == -8.0
    with pytest.raises(LawError):
        make_nonminimal_law(Arm2DofPlant(), {'K': [1.0, 2.0, 3.0]})
    with pytest.raises(LawError):
        make_nonminimal_law(Arm2DofPlant(), {'variant': 'spatial'})
    with pytest.raises(LawError):
        make_nonminimal_law(Arm2DofPlant(), {'gain': 1})


def _closed_loop(law, *, delay: float, rate_hz: float, duration: float, x0):
    plant = Arm2DofPlant()
    stepper = PlantStepper.create(plant, rate_hz=rate_hz, effort_limit=50.0)
    line: DelayLine[Measurement] = DelayLine(int(round(delay * 1e9)))
    x = np.asarray(x0, dtype=np.float64)
    errors = []
    for k in range(int(round(duration * rate_hz)) + 1):
        t_ns = k * stepper.period_ns
        errors.append(x[:2] - bahrami_reference(t_ns * 1e-9).position)
        _, meas = line.push_and_release(t_ns, Measurement(t_ns, x[:2].copy(), x[2:].copy()))
        cmd = law.step(t_ns, meas)
        x = stepper.step(t_ns, x, stepper.saturate(cmd.effort))
    return np.abs(np.array(errors))


def test_lmi_law_with_pd_gains_tracks_without_delay():
    law = make_nonminimal_law(Arm2DofPlant(), {})   # K = [-16 I, -8 I]
    ref0 = bahrami_reference(0.0)
    err = _closed_loop(law, delay=0.0, rate_hz=500.0, duration=5.0,
                       x0=[ref0.position[0] + 0.1, ref0.position[1] - 0.1, *ref0.velocity])
    assert err[-500:].max() < 1e-3


def test_predictor_tracks_at_043_s_with_zero_model_error():
    rate = 200.0
    law = make_predictor_law(Arm2DofPlant(), {'rate_hz': rate})
    ref0 = bahrami_reference(0.0)
    t0 = time.perf_counter()
    err = _closed_loop(law, delay=0.43, rate_hz=rate, duration=6.0,
                       x0=[*ref0.position, *ref0.velocity])
    assert time.perf_counter() - t0 < 20.0
    assert err[int(5.0 * rate):].max() < 0.05
    # Exact model: the prediction is exact, so the loop equals undelayed computed torque
    # (the remaining error, ~2 mm-rad, is the 5 ms zero-order hold, not the delay).
    undelayed = _closed_loop(make_predictor_law(Arm2DofPlant(), {'rate_hz': rate}), delay=0.0,
                             rate_hz=rate, duration=6.0, x0=[*ref0.position, *ref0.velocity])
    np.testing.assert_allclose(err, undelayed, atol=1e-9)


def test_predictor_recovers_from_an_initial_error_and_fixed_delay_mode():
    rate = 200.0
    law = make_predictor_law(Arm2DofPlant(), {'rate_hz': rate, 'delay': 0.43,
                                              'prediction_stride': 2})
    ref0 = bahrami_reference(0.0)
    err = _closed_loop(law, delay=0.43, rate_hz=rate, duration=6.0,
                       x0=[ref0.position[0] + 0.2, ref0.position[1], *ref0.velocity])
    assert err[0].max() == pytest.approx(0.2)
    assert err[int(5.0 * rate):].max() < 0.05


def test_predictor_prediction_matches_the_plant():
    rate = 100.0
    law = make_predictor_law(Arm2DofPlant(), {'rate_hz': rate})
    plant = Arm2DofPlant()
    x = np.array([0.1, 0.2, 0.0, 0.0])
    history = []
    for k in range(10):
        t_ns = k * 10_000_000
        history.append((t_ns, x.copy()))
        cmd = law.step(t_ns, Measurement(0, history[0][1][:2], history[0][1][2:]))
        x = rk4_step(plant.derivative, t_ns * 1e-9, x, np.clip(cmd.effort, -50, 50), 0.01,
                     scalar=True)
    x_hat = law.predict(100_000_000, Measurement(0, history[0][1][:2], history[0][1][2:]))
    np.testing.assert_allclose(x_hat, x, atol=1e-12)
