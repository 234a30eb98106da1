"""Characteristic roots of retarded DDEs, checked against independent methods.

Independent references: the Lambert-W closed form (scalar DDE), high-order Pade approximation of
exp(-s h) (polynomial roots), exact imaginary-axis crossing delays of p(s) + q exp(-s h), and
the decay rate of a time-domain simulation.
"""

from __future__ import annotations

from math import factorial

import numpy as np
import pytest
from scipy.special import lambertw

from delay_plant.motor_joints import (
    PUMA_DELAY,
    PUMA_GAINS,
    PUMA_JOINTS,
    PUMA_SIGMA,
    error_dynamics_coefficients,
)
from delay_tools.dde.roots import (
    DdeError,
    characteristic_matrix,
    delay_margin,
    rightmost_roots,
    spectral_abscissa,
    stability_h_range,
)


@pytest.fixture(autouse=True, scope='module')
def _blas(single_threaded_openblas: None) -> None:
    """Small dense eigenproblems: single-threaded BLAS (conftest)."""


def joint_system(i: int) -> tuple[np.ndarray, np.ndarray]:
    """(A0, A1) of eq. (5) for joint i (built here so this file does not import cvxpy)."""
    a1, a2, b1 = error_dynamics_coefficients(PUMA_JOINTS[i])
    k1, k2 = PUMA_GAINS[i]
    return (np.array([[0.0, 1.0], [a1 + b1 * k1, a2]]), np.array([[0.0, 0.0], [b1 * k2, 0.0]]))


def pade(tau: float, m: int) -> tuple[np.ndarray, np.ndarray]:
    """[m/m] Pade of exp(-s tau): numerator, denominator coefficients (highest power first)."""
    c = [factorial(2 * m - k) * factorial(m) / (factorial(2 * m) * factorial(k) * factorial(m - k))
         for k in range(m + 1)]
    num = np.array([c[k] * (-tau) ** k for k in range(m + 1)])[::-1]
    den = np.array([c[k] * tau ** k for k in range(m + 1)])[::-1]
    return num, den


def pade_roots_companion(A0: np.ndarray, terms: list[tuple[float, float]], m: int = 12) -> np.ndarray:
    """Roots of s^2 - a s - b0 - sum_k c_k exp(-s tau_k) with exp -> Pade, for
    x' = A0 x + sum A_k x(t - tau_k) in companion form (A_k = [[0, 0], [c_k, 0]])."""
    p = np.array([1.0, -A0[1, 1], -A0[1, 0]])
    dens = [pade(tau, m)[1] for _, tau in terms]
    nums = [pade(tau, m)[0] for _, tau in terms]
    total = p
    for d in dens:
        total = np.polymul(total, d)
    for k, (ck, _) in enumerate(terms):
        term = -ck * nums[k]
        for j, d in enumerate(dens):
            if j != k:
                term = np.polymul(term, d)
        total = np.polyadd(total, term)
    return np.roots(total)


def rightmost(z: np.ndarray, k: int) -> np.ndarray:
    return z[np.lexsort((-z.imag, -z.real))][:k]


def test_scalar_against_lambert_w() -> None:
    # x' = a x + b x(t - tau): s = a + W_k(b tau exp(-a tau)) / tau; k = 0 is the rightmost.
    a, b, tau = -1.0, -2.0, 1.0
    roots = rightmost_roots([[a]], [([[b]], tau)], n_roots=5)
    arg = b * tau * np.exp(-a * tau)
    exact = {complex(a + lambertw(arg, k) / tau) for k in (0, -1, 1, -2, 2)}
    for z in roots:
        assert min(abs(z - w) for w in exact) < 1e-10
    w0 = a + lambertw(arg, 0) / tau
    assert roots[0].real == pytest.approx(w0.real, abs=1e-12)


@pytest.mark.parametrize('i', [0, 1])
@pytest.mark.parametrize('h', [PUMA_DELAY, 1.0, 3.0])
def test_joint_roots_against_pade(i: int, h: float) -> None:
    A0, A1 = joint_system(i)
    ours = rightmost_roots(A0, [(A1, h)], n_roots=2)
    ref = rightmost(pade_roots_companion(A0, [(A1[1, 0], h)], m=12), 2)
    np.testing.assert_allclose(np.sort_complex(ours), np.sort_complex(ref), atol=1e-7)
    for z in ours:
        smin = np.linalg.svd(characteristic_matrix(z, A0, [(A1, h)]), compute_uv=False)[-1]
        assert smin < 1e-10


def test_paper_rightmost_roots_at_h01() -> None:
    A0, A1 = joint_system(0)
    r1 = rightmost_roots(A0, [(A1, 0.1)], n_roots=2)
    np.testing.assert_allclose(r1, [-0.725233, -2.224116], atol=1e-6)
    A0, A1 = joint_system(1)
    r2 = rightmost_roots(A0, [(A1, 0.1)], n_roots=2)
    np.testing.assert_allclose(r2, [-0.776542 + 3.386874j, -0.776542 - 3.386874j], atol=1e-6)


def test_decay_rate_matches_time_domain_simulation() -> None:
    """Joint 2, h = 0.1: the envelope of a simulated solution decays like exp(alpha t)."""
    A0, A1 = joint_system(1)
    h = 0.1
    alpha = spectral_abscissa(A0, [(A1, h)])
    lag = 40
    dt = h / lag
    n = int(12.0 / dt)
    xs = np.zeros((n + 1, 2))
    xs[0] = [1.0, 0.0]
    for k in range(n):                      # RK4, delayed values on the grid (mid: average)
        def d(i: int) -> np.ndarray:
            return xs[0] if i < 0 else xs[i]
        x, x0, x1 = xs[k], d(k - lag), d(k + 1 - lag)
        xm = 0.5 * (x0 + x1)
        k1 = A0 @ x + A1 @ x0
        k2 = A0 @ (x + dt / 2 * k1) + A1 @ xm
        k3 = A0 @ (x + dt / 2 * k2) + A1 @ xm
        k4 = A0 @ (x + dt * k3) + A1 @ x1
        xs[k + 1] = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    t = np.arange(n + 1) * dt
    period = 2 * np.pi / 3.386874
    edges = np.arange(2.0, 12.0, period)
    peaks = [(t[(t >= a) & (t < a + period)], np.abs(xs[(t >= a) & (t < a + period), 0]))
             for a in edges[:-1]]
    tp = np.array([tt[np.argmax(v)] for tt, v in peaks])
    vp = np.array([v.max() for _, v in peaks])
    slope = np.polyfit(tp, np.log(vp), 1)[0]
    assert slope == pytest.approx(alpha, abs=5e-3)
    assert alpha == pytest.approx(-0.776542, abs=1e-6)


def test_two_delays_against_pade() -> None:
    # x' = A0 x + A1 x(t - h) + A2 x(t - h - d), companion form, h = 0.3, d = 0.2.
    A0 = np.array([[0.0, 1.0], [-2.0, -0.8]])
    A1 = np.array([[0.0, 0.0], [-1.0, 0.0]])
    A2 = np.array([[0.0, 0.0], [0.5, 0.0]])
    delays = [(A1, 0.3), (A2, 0.5)]
    ours = rightmost_roots(A0, delays, n_roots=4)
    ref = rightmost(pade_roots_companion(A0, [(-1.0, 0.3), (0.5, 0.5)], m=12), 3)
    np.testing.assert_allclose(np.sort_complex(ours[:3]), np.sort_complex(ref), atol=1e-7)
    # The 4th root (about -13.23 +- 16.18j) is where [12/12] Pade is no longer accurate
    # (|s tau| ~ 10); it is checked by its residual instead.
    for z in ours:
        assert np.linalg.svd(characteristic_matrix(z, A0, delays), compute_uv=False)[-1] < 1e-10
    assert ours[3].real == pytest.approx(-13.231490, abs=1e-5)


def test_scalar_delay_margin_is_pi_over_2() -> None:
    # x' = -x(t - h) is stable iff h < pi/2 (root pair +-j at h = pi/2).
    res = stability_h_range([[0.0]], [[-1.0]], h_max=3.0, n_scan=30, tol=1e-10)
    assert len(res.intervals) == 1
    assert res.intervals[0][0] == 0.0
    assert res.intervals[0][1] == pytest.approx(np.pi / 2, abs=1e-8)
    assert res.delay_margin == res.intervals[0][1]


def _crossing_delays(p: np.ndarray, q: float, h_max: float) -> np.ndarray:
    """Exact h where p(j w) + q exp(-j w h) = 0 for some w > 0 (p: s^2 + p1 s + p0)."""
    p1, p0 = p
    # |p(jw)|^2 = q^2: (p0 - w^2)^2 + p1^2 w^2 - q^2 = 0, a quadratic in u = w^2
    u = np.roots([1.0, p1 ** 2 - 2 * p0, p0 ** 2 - q ** 2])
    out = []
    for uu in u:
        if abs(uu.imag) < 1e-12 and uu.real > 0:
            w = np.sqrt(uu.real)
            phase = np.angle(-(-w ** 2 + p0 + 1j * p1 * w) / q)      # = -w h (mod 2 pi)
            h0 = np.mod(-phase, 2 * np.pi) / w
            out.extend(h0 + 2 * np.pi * k / w for k in range(50) if h0 + 2 * np.pi * k / w <= h_max)
    return np.sort(np.array(out))


def test_stability_switches_against_exact_crossings() -> None:
    # s^2 + 0.5 s + 4 + 1.5 exp(-s h): |p(jw)| = 1.5 at w^2 = 5 and w^2 = 2.75, so roots cross
    # the axis back and forth (stability switches).
    A0 = np.array([[0.0, 1.0], [-4.0, -0.5]])
    A1 = np.array([[0.0, 0.0], [-1.5, 0.0]])
    h_max = 6.0
    res = stability_h_range(A0, A1, h_max=h_max, n_scan=120, tol=1e-10)
    exact = _crossing_delays(np.array([0.5, 4.0]), 1.5, h_max)
    ends = [e for iv in res.intervals for e in iv if 0.0 < e < h_max]
    assert len(res.intervals) >= 2                      # at least one switch back to stability
    for e in ends:
        assert np.min(np.abs(exact - e)) < 1e-7
    assert res.delay_margin == pytest.approx(exact[0], abs=1e-7)


@pytest.mark.parametrize('i', [0, 1])
def test_paper_joints_are_delay_independent_stable(i: int) -> None:
    # |p(j w)| > |q| for all w (joint 1: min |p| = 0.971 > 0.648; joint 2: 5.42 > 2.42), so no
    # root ever reaches the imaginary axis: the exact stability range in h is [0, inf).
    A0, A1 = joint_system(i)
    p1, p0, q = -A0[1, 1], -A0[1, 0], -A1[1, 0]
    assert _crossing_delays(np.array([p1, p0]), q, 100.0).size == 0
    res = stability_h_range(A0, A1, h_max=6.0, n_scan=30)
    assert res.intervals == ((0.0, 6.0),)


def test_decay_sigma_ranges_of_paper_joints() -> None:
    """h with rightmost real part <= -sigma (sigma = 0.2): joint 1 [0, 3.4701); joint 2
    [0, 2.7923) and (3.5055, 3.9858). Each end is re-checked by the Pade roots."""
    expected = {0: [(0.0, 3.470109)], 1: [(0.0, 2.792294), (3.505539, 3.985769)]}
    for i, want in expected.items():
        A0, A1 = joint_system(i)
        res = stability_h_range(A0, A1, h_max=6.0, sigma=PUMA_SIGMA, n_scan=60)
        assert len(res.intervals) == len(want)
        for (lo, hi), (wlo, whi) in zip(res.intervals, want):
            assert lo == pytest.approx(wlo, abs=1e-6)
            assert hi == pytest.approx(whi, abs=1e-6)
        for lo, hi in res.intervals:
            for end in (lo, hi):
                if end == 0.0:
                    continue
                ref = rightmost(pade_roots_companion(A0, [(A1[1, 0], end)], m=14), 1)[0]
                assert ref.real == pytest.approx(-PUMA_SIGMA, abs=1e-6)
    A0, A1 = joint_system(0)
    assert delay_margin(A0, A1, h_max=6.0, sigma=PUMA_SIGMA, n_scan=60) == pytest.approx(
        3.470109, abs=1e-6)


def test_argument_errors() -> None:
    with pytest.raises(DdeError, match='A0'):
        rightmost_roots(np.zeros((2, 3)), [])
    with pytest.raises(DdeError, match='delay must be'):
        rightmost_roots(np.zeros((1, 1)), [([[1.0]], -0.1)])
    with pytest.raises(DdeError, match='shape'):
        rightmost_roots(np.zeros((2, 2)), [(np.zeros((1, 1)), 0.1)])
    with pytest.raises(ValueError, match='h_max'):   # DdeError is a ValueError
        stability_h_range([[0.0]], [[-1.0]], h_max=0.0)
    # no delay: plain eigenvalues
    np.testing.assert_allclose(rightmost_roots([[-1.0, 0.0], [0.0, -2.0]], [], n_roots=2), [-1, -2])
