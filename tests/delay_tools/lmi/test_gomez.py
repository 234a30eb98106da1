"""Theorem 4 of Gomez (LMI (9)) pinned against the paper's Sec. 3 example (PUMA joints 1, 2)."""

from __future__ import annotations

import numpy as np
import pytest

from delay_plant.motor_joints import (
    PUMA_DELAY,
    PUMA_GAINS,
    PUMA_JOINTS,
    PUMA_SIGMA,
    disturbance_bound,
    error_dynamics_coefficients,
)
from delay_tools.dde import roots as dde_roots
from delay_tools.lmi.gomez import (
    LmiArgumentError,
    check_theorem4,
    closed_loop_matrices,
    hurwitz_margin,
    lmi_matrix,
    max_h,
    min_mu,
    mu_bound,
    solve_theorem4,
)

SIGMA, H = PUMA_SIGMA, PUMA_DELAY            # 0.2 1/s, 0.1 s (paper, Sec. 3)

#: (P, r) printed in Sec. 3 for joint 1 and joint 2.
PRINTED = (
    (np.array([[1.550, 0.5096], [0.5096, 0.4584]]), 1.0665),
    (np.array([[4.3420, 0.1300], [0.1300, 0.4258]]), 0.0265),
)


def coeffs(i: int) -> dict[str, float]:
    a1, a2, b1 = error_dynamics_coefficients(PUMA_JOINTS[i])
    return {'a1': a1, 'a2': a2, 'b1': b1}


def gains(i: int) -> tuple[float, float]:
    return PUMA_GAINS[i]


@pytest.mark.parametrize('i, expected', [(0, -0.4948755), (1, -0.7047134)])
def test_e_plus_sigma_hurwitz_for_paper_gains(i: int, expected: float) -> None:
    # E has characteristic polynomial s^2 + (B/J) s + (r K / J)(k1 + k2):
    #   joint 1: s^2 + 3.02446 s + 1.61877 -> roots -0.69488, -2.32958;
    #   joint 2: s^2 + 1.80943 s + 12.22620 -> roots -0.90471 +- 3.37753 j.
    k1, k2 = gains(i)
    margin = hurwitz_margin(k1, k2, SIGMA, **coeffs(i))
    assert margin == pytest.approx(expected, abs=1e-6)
    assert margin < 0


@pytest.mark.parametrize('i', [0, 1])
def test_lmi9_feasible_at_h01(i: int) -> None:
    k1, k2 = gains(i)
    res = solve_theorem4(k1, k2, SIGMA, H, **coeffs(i))
    assert res.feasible, res
    assert res.certificate < 0
    assert res.P is not None and res.r is not None and res.r > 0
    assert np.linalg.eigvalsh(res.P).min() > 0
    # the numpy certificate is the solver's margin (L <= t I is tight at the optimum)
    assert res.certificate == pytest.approx(res.margin, abs=1e-6)
    assert check_theorem4(res.P, res.r, k1, k2, SIGMA, H, **coeffs(i)) == res.certificate
    # SCS cross-check of the optimal margin (trace(P) = 1 normalisation)
    scs = solve_theorem4(k1, k2, SIGMA, H, **coeffs(i), solver='SCS', eps=1e-9)
    assert scs.feasible
    assert scs.margin == pytest.approx(res.margin, abs=1e-4)


def test_printed_P_joint1_satisfies_lmi9() -> None:
    P, r = PRINTED[0]
    cert = check_theorem4(P, r, *gains(0), SIGMA, H, **coeffs(0))
    assert cert == pytest.approx(-0.681949, abs=1e-5)
    assert np.linalg.eigvalsh(P).min() > 0


def test_printed_P_joint2_violates_lmi9_as_printed() -> None:
    """Erratum: the printed joint-2 certificate does not satisfy LMI (9).

    Evidence (computed here, h = 0.1, sigma = 0.2, (k1, k2) = (215, 53), Table 1 joint 2):
      * lambda_max(L(P, r)) = +0.2737 with the printed P and r = 0.0265 (not < 0);
      * the cause is the r-dependent part: R = h^2 r k2^2 = 0.7444 in the (2,2) entry. With that
        term removed the 2x2 block is negative definite (P is a good Lyapunov matrix for
        E + sigma I); the printed P satisfies (9) only for r in about (7.5e-4, 1.17e-2);
      * readings that make the printed pair pass: r = 0.00265 (a dropped zero: -0.0017),
        R built with k2 instead of k2^2 (-0.0247), or the LMI without the 2 sigma diag(P, 0)
        term, i.e. M(P, r) < 0 only (-0.0231). No single Table 1 entry misread explains it (it
        would need J_m in (5.29, 6.00), K_m in (16.6, 21.4) or r_m in (0.0067, 0.0086)).
      * the paper's *claim* stands: (9) is feasible for joint 2 at h = 0.1 (solver, above).
    The text extraction of this passage is clean, so this is a slip of the paper, not of the
    extraction. The check is not adjusted.
    """
    P, r = PRINTED[1]
    k1, k2 = gains(1)
    c = coeffs(1)
    cert = check_theorem4(P, r, k1, k2, SIGMA, H, **c)
    assert cert == pytest.approx(0.273721, abs=1e-5)
    assert cert > 0
    # the evidence listed above
    assert H * H * r * k2 * k2 == pytest.approx(0.744385, abs=1e-6)
    L = lmi_matrix(P, r, k1, k2, SIGMA, H, **c)
    L[1, 1] -= H * H * r * k2 * k2
    assert np.linalg.eigvalsh(L[:2, :2]).max() < 0
    assert check_theorem4(P, 0.00265, k1, k2, SIGMA, H, **c) == pytest.approx(-0.0016855, abs=1e-6)
    assert check_theorem4(P, 0.0118, k1, k2, SIGMA, H, **c) > 0
    assert check_theorem4(P, 0.0117, k1, k2, SIGMA, H, **c) < 0
    without_2sigma = lmi_matrix(P, r, k1, k2, SIGMA, H, **c)
    without_2sigma[:2, :2] -= 2 * SIGMA * P
    assert np.linalg.eigvalsh(without_2sigma).max() == pytest.approx(-0.023141, abs=1e-5)


def test_lmi_monotone_in_h_for_fixed_certificate() -> None:
    # Justifies bisection in max_h: for fixed (P, r) the certificate cannot decrease with h.
    P, r = PRINTED[0]
    certs = [check_theorem4(P, r, *gains(0), SIGMA, h, **coeffs(0)) for h in np.linspace(0.01, 3, 60)]
    assert np.all(np.diff(certs) >= -1e-12)


@pytest.mark.parametrize('i, expected', [(0, 2.4394), (1, 0.52382)])
def test_max_h(i: int, expected: float) -> None:
    k1, k2 = gains(i)
    tol = 1e-4
    h_max = max_h(k1, k2, SIGMA, **coeffs(i), tol=tol)
    assert h_max == pytest.approx(expected, abs=2 * tol)
    assert solve_theorem4(k1, k2, SIGMA, h_max, **coeffs(i)).feasible
    assert not solve_theorem4(k1, k2, SIGMA, h_max + 2 * tol, **coeffs(i)).feasible
    # Theorem 4 gives decay rate sigma for eta = 0, so the exact DDE must agree at h_max.
    A0, A1 = closed_loop_matrices(k1, k2, **coeffs(i))
    assert dde_roots.spectral_abscissa(A0, [(A1, h_max)]) < -SIGMA


def test_max_h_without_hurwitz_is_zero() -> None:
    # k1 + k2 < 0 makes E unstable: (9) is infeasible for every h.
    assert max_h(-3.0, 1.0, SIGMA, **coeffs(0), tol=1e-3) == 0.0


def test_mu_bound_printed_and_minimised() -> None:
    # m = r_m^2 sup|tau| / J_m with tau = sin(10 t) (paper: eta = [0, r^2 tau / J]).
    m1 = disturbance_bound(PUMA_JOINTS[0], 1.0)
    assert m1 == pytest.approx(2.2358e-4, rel=1e-4)
    P, r = PRINTED[0]
    mu_printed = mu_bound(P, r, m1, sigma=SIGMA)
    # m ||P|| / (sigma lambda_min(P)) = 2.2358e-4 * 1.75092 / (0.2 * 0.25748)
    assert mu_printed == pytest.approx(7.6020e-3, rel=1e-4)
    best = min_mu(*gains(0), SIGMA, H, m1, **coeffs(0))
    assert best.feasible and best.certificate < 0
    assert best.mu == pytest.approx(1.66356e-3, rel=1e-3)
    assert best.mu <= mu_printed
    solved = solve_theorem4(*gains(0), SIGMA, H, **coeffs(0))
    assert best.mu <= mu_bound(solved.P, solved.r, m1, sigma=SIGMA) + 1e-12
    scs = min_mu(*gains(0), SIGMA, H, m1, **coeffs(0), solver='SCS')
    assert scs.mu == pytest.approx(best.mu, rel=1e-3)
    # joint 2 (its printed P is not a certificate; the minimum is)
    m2 = disturbance_bound(PUMA_JOINTS[1], 1.0)
    best2 = min_mu(*gains(1), SIGMA, H, m2, **coeffs(1))
    assert best2.feasible
    assert best2.mu == pytest.approx(8.481e-4, rel=1e-3)


def test_practical_bound_holds_in_simulation() -> None:
    """Closed loop (5) of joint 1 with eta = [0, r^2 sin(10 t)/J]: |x| ends far below mu_min."""
    k1, k2 = gains(0)
    c = coeffs(0)
    A0, A1 = closed_loop_matrices(k1, k2, **c)
    j = PUMA_JOINTS[0]
    m = disturbance_bound(j, 1.0)
    mu = min_mu(k1, k2, SIGMA, H, m, **c).mu
    dt = H / 50
    lag = 50
    n_steps = int(15.0 / dt)
    xs = np.zeros((n_steps + 1, 2))
    xs[0] = [0.05, 0.0]
    hist0 = xs[0].copy()                          # phi(theta) = x(0) on [-h, 0]

    def delayed(k: int, half: bool) -> np.ndarray:
        i = k - lag
        if i < 0:
            return hist0
        return 0.5 * (xs[i] + xs[i + 1]) if half else xs[i]

    def f(t: float, x: np.ndarray, xd: np.ndarray) -> np.ndarray:
        return A0 @ x + A1 @ xd + np.array([0.0, j.r ** 2 / j.J_m * np.sin(10 * t)])

    for k in range(n_steps):
        t, x = k * dt, xs[k]
        d0, dh, d1 = delayed(k, False), delayed(k, True), delayed(k + 1, False)
        k1_ = f(t, x, d0)
        k2_ = f(t + dt / 2, x + dt / 2 * k1_, dh)
        k3_ = f(t + dt / 2, x + dt / 2 * k2_, dh)
        k4_ = f(t + dt, x + dt * k3_, d1)
        xs[k + 1] = x + dt / 6 * (k1_ + 2 * k2_ + 2 * k3_ + k4_)
    late = np.linalg.norm(xs[int(10.0 / dt):], axis=1)
    assert late.max() < mu
    assert mu == pytest.approx(1.6636e-3, rel=1e-3)


def test_argument_errors() -> None:
    with pytest.raises(LmiArgumentError, match='sigma'):
        solve_theorem4(3.0, 2.0, 0.0, 0.1, **coeffs(0))
    with pytest.raises(LmiArgumentError, match='h'):
        check_theorem4(np.eye(2), 1.0, 3.0, 2.0, 0.2, -0.1, **coeffs(0))
    with pytest.raises(LmiArgumentError, match='P must be symmetric'):
        check_theorem4([[1.0, 0.2], [0.0, 1.0]], 1.0, 3.0, 2.0, 0.2, 0.1, **coeffs(0))
    with pytest.raises(LmiArgumentError, match='positive definite'):
        mu_bound(-np.eye(2), 1.0, 1.0, sigma=0.2)
    with pytest.raises(ValueError):                 # LmiArgumentError is a ValueError
        mu_bound(np.eye(2), 0.0, 1.0, sigma=0.2)
