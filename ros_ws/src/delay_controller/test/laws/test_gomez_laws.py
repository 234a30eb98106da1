"""Gomez control laws (11)-(13), the trapezoidal reference and the stamped delay history."""

from __future__ import annotations

import numpy as np
import pytest

from delay_controller.errors import LawError
from delay_controller.history import StampedHistory, delay_steps
from delay_controller.laws.base import tracking_error
from delay_controller.laws.delay_based import delay_based_voltage_paper as delay_based_voltage
from delay_controller.laws.pd import pd_voltage_paper as pd_voltage
from delay_controller.references import TrapezoidalProfile
from delay_plant.integrator import rk4_step
from delay_plant.motor_joints import PUMA_DELAY, PUMA_GAINS, feedforward_voltage, make_motor_joints

MS = 1_000_000  # ns


# ----------------------------------------------------------------------------------------------
# Laws.
# ----------------------------------------------------------------------------------------------

def test_tracking_error_sign() -> None:
    # e = q_d - q: the joint lags behind a positive reference -> positive error.
    np.testing.assert_array_equal(tracking_error([1.0, 0.0], [0.25, 0.5]), [0.75, -0.5])


def test_delay_based_voltage_by_hand() -> None:
    v = delay_based_voltage([0.5, -1.0], [0.1, 0.2], [0.3, -0.4], [3.0, 215.0], [2.0, 53.0])
    np.testing.assert_allclose(v, [0.5 + 0.3 + 0.6, -1.0 + 43.0 - 21.2])
    # scalar gains broadcast over joints
    np.testing.assert_allclose(delay_based_voltage([0, 0], [1, 2], [0, 0], 2.0, 1.0), [2.0, 4.0])
    with pytest.raises(LawError, match='broadcast'):
        delay_based_voltage([0, 0], [1, 2, 3], [0, 0], 1.0, 1.0)
    with pytest.raises(LawError, match='e_delayed'):
        delay_based_voltage([0, 0], [1, 2], [0, np.nan], 1.0, 1.0)


def test_pd_voltage_by_hand() -> None:
    v = pd_voltage([1.0, 0.0], [0.2, -0.1], [0.1, 0.0], 0.01, [3.0, 215.0], [2.0, 53.0])
    np.testing.assert_allclose(v, [1.0 + 0.6 + 2.0 * 10.0, -21.5 + 53.0 * -10.0])
    with pytest.raises(LawError, match='dt'):
        pd_voltage([0.0], [0.0], [0.0], 0.0, 1.0, 1.0)


# ----------------------------------------------------------------------------------------------
# Trapezoidal profile (hand-computed values).
# ----------------------------------------------------------------------------------------------

def test_trapezoid_hand_values() -> None:
    # Joint 1: 0 -> 1 rad, v 0.5, a 1: t_acc 0.5 s (0.125 rad), cruise 1.5 s (0.75 rad), T 2.5 s.
    # Joint 2: 1 -> -1 rad (2 rad), v 1, a 2: t_acc 0.5 s (0.25 rad), cruise 1.5 s, T 2.5 s.
    prof = TrapezoidalProfile([0.0, 1.0], [1.0, -1.0], [0.5, 1.0], [1.0, 2.0], t_start=1.0)
    np.testing.assert_allclose(prof.durations, [2.5, 2.5])
    np.testing.assert_allclose(prof.peak_speeds, [0.5, 1.0])
    assert prof.t_end == pytest.approx(3.5)
    cases = {
        0.5: ([0.0, 1.0], [0.0, 0.0], [0.0, 0.0]),                 # before t_start
        1.25: ([0.03125, 1.0 - 0.0625], [0.25, -0.5], [1.0, -2.0]),  # accelerating
        2.0: ([0.375, 0.25], [0.5, -1.0], [0.0, 0.0]),             # cruising
        3.25: ([0.96875, -0.9375], [0.25, -0.5], [-1.0, 2.0]),     # decelerating
        4.0: ([1.0, -1.0], [0.0, 0.0], [0.0, 0.0]),                # done
    }
    for t, (q, qd, qdd) in cases.items():
        got = prof.sample(t)
        np.testing.assert_allclose(got[0], q, atol=1e-15)
        np.testing.assert_allclose(got[1], qd, atol=1e-15)
        np.testing.assert_allclose(got[2], qdd, atol=1e-15)


def test_trapezoid_triangular_case() -> None:
    # 0 -> 0.16 rad with v_max 1, a_max 1: v_max not reached; peak sqrt(0.16) = 0.4, T = 0.8 s.
    prof = TrapezoidalProfile([0.0], [0.16], 1.0, 1.0)
    np.testing.assert_allclose(prof.peak_speeds, [0.4])
    np.testing.assert_allclose(prof.durations, [0.8])
    q, qd, qdd = prof.sample(0.4)
    np.testing.assert_allclose((q[0], qd[0], qdd[0]), (0.08, 0.4, -1.0))  # right-continuous acc
    q, qd, qdd = prof.sample(0.6)
    np.testing.assert_allclose((q[0], qd[0], qdd[0]), (0.14, 0.2, -1.0))
    q, qd, qdd = prof.sample(0.8)
    np.testing.assert_allclose((q[0], qd[0], qdd[0]), (0.16, 0.0, 0.0))


def test_trapezoid_is_consistent_and_bounded() -> None:
    prof = TrapezoidalProfile([0.0, 0.3, 2.0], [1.2, 0.3, -0.1], [0.7, 1.0, 3.0], [2.0, 1.0, 1.5])
    ts = np.linspace(-0.5, prof.t_end + 0.5, 4001)
    q, qd, qdd = (np.array(a) for a in zip(*(prof.sample(t) for t in ts)))
    dt = ts[1] - ts[0]
    np.testing.assert_allclose(np.gradient(q, dt, axis=0), qd, atol=1e-2)
    np.testing.assert_allclose(np.cumsum(qdd, axis=0) * dt + qd[0], qd, atol=1.5e-2)
    assert np.all(np.abs(qd) <= np.array([0.7, 1.0, 3.0]) + 1e-12)
    np.testing.assert_array_equal(q[:, 1], 0.3)              # joint already at its goal
    np.testing.assert_allclose(q[-1], [1.2, 0.3, -0.1])


def test_trapezoid_rejects_bad_limits() -> None:
    with pytest.raises(LawError, match='v_max'):
        TrapezoidalProfile([0.0], [1.0], 0.0, 1.0)
    with pytest.raises(LawError, match='a_max'):
        TrapezoidalProfile([0.0], [1.0], 1.0, -1.0)
    with pytest.raises(LawError, match='same shape'):
        TrapezoidalProfile([0.0, 1.0], [1.0], 1.0, 1.0)


# ----------------------------------------------------------------------------------------------
# Stamped history.
# ----------------------------------------------------------------------------------------------

def test_delay_steps() -> None:
    assert delay_steps(0.1, 0.001) == 100
    assert delay_steps(0.0, 0.001) == 0
    with pytest.raises(LawError, match='not an integer multiple'):
        delay_steps(0.1005, 0.001)


def test_history_returns_initial_then_exact_delayed_samples() -> None:
    hist = StampedHistory(MS, np.zeros(2), max_delay_ns=100 * MS)
    h = 100 * MS
    for k in range(300):
        s = 5_000 * MS + k * MS
        hist.push(s, np.array([k, -k], dtype=float))
        got = hist.delayed(s, h)
        expected = [0.0, 0.0] if k < 100 else [k - 100, 100 - k]
        np.testing.assert_array_equal(got, expected)
    assert len(hist) <= 102                                  # old samples are dropped
    np.testing.assert_array_equal(hist.delayed(s, 0), [299, -299])


def test_history_rejects_non_multiple_delay() -> None:
    hist = StampedHistory(MS, [0.0], max_delay_ns=100 * MS)
    hist.push(0, [1.0])
    with pytest.raises(LawError, match='not an integer multiple of the sample period'):
        hist.delayed(10 * MS, 1_500_000)
    with pytest.raises(LawError, match='not an integer multiple'):
        StampedHistory(MS, [0.0], max_delay_ns=int(2.5 * MS))
    with pytest.raises(LawError, match='exceeds max_delay_ns'):
        hist.delayed(10 * MS, 200 * MS)
    with pytest.raises(LawError, match='must increase'):
        hist.push(0, [2.0])
    with pytest.raises(LawError, match='shape'):
        hist.push(MS, [1.0, 2.0])
    with pytest.raises(LawError, match='no sample yet'):
        hist.delayed(5 * MS, 0)


def test_history_absorbs_stamp_jitter() -> None:
    hist = StampedHistory(MS, [0.0], max_delay_ns=10 * MS)
    jitter = [0, 3_000, -2_000, 1_000, -4_000, 0, 2_500, -1_500, 0, 4_000, 0, 0, 0, 0]
    for k, j in enumerate(jitter):
        hist.push(k * MS + j + 1_000_000_000, [float(k)])
    # read 10 periods back from the (jittered) stamp of sample 13 -> sample 3
    assert hist.delayed(13 * MS + 1_000_000_000, 10 * MS)[0] == 3.0


# ----------------------------------------------------------------------------------------------
# The laws in a sampled loop (joint models of delay_plant, 1 kHz, h = 0.1 s).
# ----------------------------------------------------------------------------------------------

def test_sampled_delay_based_loop_tracks_trapezoid() -> None:
    plant = make_motor_joints({'disturbance': 'sin10'})
    k1 = np.array([g[0] for g in PUMA_GAINS])
    k2 = np.array([g[1] for g in PUMA_GAINS])
    prof = TrapezoidalProfile([0.0, 0.0], [1.0, -0.5], 1.0, 2.0, t_start=0.5)
    dt_ns = MS
    h_ns = delay_steps(PUMA_DELAY, 1e-3) * dt_ns
    hist = StampedHistory(dt_ns, np.zeros(2), max_delay_ns=h_ns)
    x = np.zeros(4)
    worst = np.zeros(2)
    for k in range(6000):
        t = k * 1e-3
        q_d, qd_d, qdd_d = prof.sample(t)
        e = tracking_error(q_d, x[:2])
        hist.push(k * dt_ns, e)
        v = delay_based_voltage(feedforward_voltage(plant.joints, q_d, qd_d, qdd_d), e,
                                hist.delayed(k * dt_ns, h_ns), k1, k2)
        x = rk4_step(plant.derivative, t, x, v, 1e-3)
        worst = np.maximum(worst, np.abs(e))
    # The feedforward does the tracking; the loop only fights the r^2 sin(10 t) load and the
    # zero-order hold of u_pr: the error stays below 1e-3 rad (4e-4 / 2e-4 rad computed) and
    # ends near zero.
    assert np.all(worst < 1e-3)
    q_end = x[:2]
    np.testing.assert_allclose(q_end, [1.0, -0.5], atol=1e-4)
