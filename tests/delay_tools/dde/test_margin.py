"""Tests of delay_tools.dde.margin: exact delay margin of e' = A e + BK e(t - d).

Pinned: the critically damped computed-torque loop e'' = -2 wn e'(t-d) - wn^2 e(t-d) loses
stability at d = 0.647409 / wn (closed form: (w/wn)^2 = 2 + sqrt(5), d wn = atan(2 w/wn) / (w/wn)),
checked by the algebraic (Kronecker) method, by the spectral (Chebyshev + Newton) method and by
a time-domain simulation.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from delay_tools.dde.margin import (
    characteristic_roots,
    computed_torque_margin,
    computed_torque_matrices,
    crossings,
    decoupled_blocks,
    exact_delay_margin,
    newton_root,
    rightmost_root,
)

CT_COEFF = 0.6474092032825336   # d_margin * wn for kp = wn^2, kd = 2 wn


def _coupled_system() -> tuple[np.ndarray, np.ndarray]:
    """m = 2 double integrators with coupled PD-type delayed feedback (k = 4)."""
    Kp = np.array([[2.0, 0.5], [0.3, 1.0]])
    Kd = np.array([[1.5, 0.4], [-0.2, 2.0]])
    A = np.zeros((4, 4))
    A[:2, 2:] = np.eye(2)
    BK = np.zeros((4, 4))
    BK[2:, :2] = -Kp
    BK[2:, 2:] = -Kd
    return A, BK


def _simulate_growth(kp: float, kd: float, d: float, t_end: float = 60.0,
                     steps_per_delay: int = 1000) -> float:
    """Ratio of late to early peak |e| of e'' = -kd e'(t-d) - kp e(t-d) (Heun, history e = 1)."""
    dt = d / steps_per_delay
    n = int(t_end / dt)
    e = np.empty(n + steps_per_delay + 1)
    v = np.empty_like(e)
    e[:steps_per_delay + 1] = 1.0
    v[:steps_per_delay + 1] = 0.0
    lag = steps_per_delay
    for i in range(steps_per_delay, steps_per_delay + n):
        a0 = -kd * v[i - lag] - kp * e[i - lag]
        a1 = -kd * v[i + 1 - lag] - kp * e[i + 1 - lag]   # still history: lag >= 1
        e[i + 1] = e[i] + dt * (v[i] + 0.5 * dt * a0)
        v[i + 1] = v[i] + 0.5 * dt * (a0 + a1)
    traj = np.abs(e[steps_per_delay:])
    quarter = traj.size // 4
    return float(traj[-quarter:].max() / traj[quarter:2 * quarter].max())


@pytest.mark.parametrize('wn', [0.5, 1.0, 3.0, 20.0])
def test_critically_damped_computed_torque(wn: float) -> None:
    A, BK = computed_torque_matrices([wn ** 2, wn ** 2], [2 * wn, 2 * wn])
    closed = computed_torque_margin(wn ** 2, 2 * wn)
    assert closed * wn == pytest.approx(CT_COEFF, rel=1e-12)
    assert exact_delay_margin(A, BK) * wn == pytest.approx(CT_COEFF, rel=1e-10)
    assert exact_delay_margin(A, BK, method='spectral') * wn == pytest.approx(CT_COEFF, rel=1e-9)
    w = math.sqrt(2 + math.sqrt(5)) * wn
    s = rightmost_root(A, BK, closed)
    assert abs(s.real) < 1e-8 * wn and abs(abs(s.imag) - w) < 1e-8 * wn


def test_brief_value_0647() -> None:
    # The brief's "~0.647 / wn" checks out (to 4e-4).
    assert computed_torque_margin(1.0, 2.0) == pytest.approx(0.647, abs=5e-4)


def test_time_domain_simulation_brackets_margin() -> None:
    d_star = CT_COEFF
    assert _simulate_growth(1.0, 2.0, 0.95 * d_star) < 0.5
    assert _simulate_growth(1.0, 2.0, 1.05 * d_star) > 2.0


def test_coupled_system_two_methods_agree() -> None:
    A, BK = _coupled_system()
    assert np.linalg.eigvals(A + BK).real.max() < 0
    assert len(decoupled_blocks(A, BK)) == 1
    d_k = exact_delay_margin(A, BK)
    d_s = exact_delay_margin(A, BK, method='spectral')
    assert 0 < d_k < math.inf
    assert d_s == pytest.approx(d_k, rel=1e-8)
    w, d0 = crossings(A, BK)[0]
    assert d0 == pytest.approx(d_k, rel=1e-8)
    s = rightmost_root(A, BK, d_k)
    assert abs(s.real) < 1e-8 and abs(abs(s.imag) - w) < 1e-7
    assert rightmost_root(A, BK, 0.98 * d_k).real < 0 < rightmost_root(A, BK, 1.02 * d_k).real


def test_known_scalar_cases() -> None:
    # e' = -k e(t-d): margin pi / (2k).
    for k in (0.5, 2.0):
        assert exact_delay_margin([[0.0]], [[-k]]) == pytest.approx(math.pi / (2 * k), rel=1e-12)
        assert exact_delay_margin([[0.0]], [[-k]], method='spectral') == pytest.approx(
            math.pi / (2 * k), rel=1e-9)
    # e' = -2 e + e(t-d): stable for every d (|b| < -a).
    assert exact_delay_margin([[-2.0]], [[1.0]]) == math.inf
    assert exact_delay_margin([[-2.0]], [[1.0]], method='spectral') == math.inf
    # Unstable without delay: margin 0.
    A, BK = computed_torque_matrices([1.0], [-0.1])
    assert exact_delay_margin(A, BK) == 0.0


def test_roots_and_newton() -> None:
    A, BK = _coupled_system()
    r0 = characteristic_roots(A, BK, 0.0)
    np.testing.assert_allclose(sorted(r0.real), sorted(np.linalg.eigvals(A + BK).real), atol=1e-12)
    d = 0.4
    roots = characteristic_roots(A, BK, d, count=6)
    assert np.all(np.diff(roots.real) <= 1e-12)
    for s in roots:
        T = s * np.eye(4) - A - BK * np.exp(-s * d)
        assert np.linalg.svd(T, compute_uv=False).min() < 1e-9 * (1 + abs(s))
    s, ok = newton_root(A, BK, d, roots[0] + 0.01)
    assert ok and abs(s - roots[0]) < 1e-9


def test_decoupled_blocks_min_over_joints() -> None:
    A, BK = computed_torque_matrices([1.0, 9.0], [2.0, 6.0])   # wn = 1 and 3
    assert len(decoupled_blocks(A, BK)) == 2
    assert exact_delay_margin(A, BK) == pytest.approx(CT_COEFF / 3.0, rel=1e-10)


def test_bad_inputs() -> None:
    with pytest.raises(ValueError):
        exact_delay_margin(np.zeros((2, 2)), np.zeros((3, 3)))
    with pytest.raises(ValueError):
        exact_delay_margin(np.zeros((2, 2)), np.zeros((2, 2)), method='nope')  # type: ignore
    with pytest.raises(ValueError):
        rightmost_root(np.zeros((1, 1)), np.zeros((1, 1)), -1.0)
    with pytest.raises(ValueError):
        computed_torque_margin(0.0, 1.0)
