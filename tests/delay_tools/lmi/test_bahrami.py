"""Tests of delay_tools.lmi.bahrami: LMIs (9)-(13) of Bahrami & Namvar, Theorem 1.

Pinned numbers (Clarabel 0.11, cvxpy 1.9, eps = 1e-6, structure 'reduced', tol 1e-3 s):

* The printed parameter set (beta1 = 1.7, beta2 = 260, delta1 = delta2 = 100, h = 0.1) is
  INFEASIBLE for every d > 0.  The paper's d_ana = 0.43 s does not check out.  Evidence: both
  solvers report infeasible; the maximum-margin problem has optimum t* = -0.0385 at d = 0.43 s
  (Clarabel and SCS agree); and it is proved: h <= 1 admits F = -h I, which cancels the feedback,
  and the identity in ``neutral_witness`` then contradicts (9), (10), (13) (necessary condition
  (N2) h > 1).  Separately (N1) d < (beta1 - 1)/beta2 = 2.7 ms for beta2 = 260.
* Repaired set: only beta2 and h changed, beta2 = 0.01, h = 10 (beta1 = 1.7, delta1 = delta2 = 100
  as printed): d_max = 0.5068 s.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from delay_tools.dde.margin import exact_delay_margin
from delay_tools.errors import LmiError
from delay_tools.lmi.bahrami import (
    LMI_NAMES,
    LmiProblem,
    assemble_lmi9,
    certificate,
    feasibility_map,
    lmi_blocks_numpy,
    make_variables,
    max_delay,
    max_margin,
    necessary_conditions,
    neutral_witness,
    psi_matrix,
    synthesize,
    system_matrices,
)

PAPER = dict(beta1=1.7, beta2=260.0, delta1=100.0, delta2=100.0, h=0.1)
REPAIRED = dict(beta1=1.7, beta2=0.01, delta1=100.0, delta2=100.0, h=10.0)
REPAIRED_DMAX = 0.5068   # s, Clarabel, eps 1e-6, tol 1e-3 (bisection lower end)


def _random_spd(rng: np.random.Generator, n: int, scale: float = 1.0) -> np.ndarray:
    G = rng.standard_normal((n, n))
    return scale * (G @ G.T / n + 0.5 * np.eye(n))


def _random_values(rng: np.random.Generator, m: int) -> dict:
    k = 2 * m
    vals = {name: _random_spd(rng, k) for name in ('Z', 'W', 'E11', 'E22', 'E33')}
    for name in ('X1', 'E12', 'E13', 'E23'):
        vals[name] = rng.standard_normal((k, k))
    vals['X'] = rng.standard_normal((m, k))
    vals['gamma'] = float(rng.uniform(0.5, 2.0))
    return vals


def _hand_lmi9_m1(v: dict, lam: float, d: float, beta1: float, delta1: float, delta2: float,
                  h: float) -> np.ndarray:
    """LMI (9) for m = 1 (k = 2), typed in from the paper independently of the module."""
    A = np.array([[0.0, 1.0], [0.0, 0.0]])
    B = np.array([[0.0], [1.0]])
    M = B / lam
    N = np.array([[lam / h]])
    Z, W, X, X1, g = v['Z'], v['W'], v['X'], v['X1'], v['gamma']
    G11 = A @ Z + Z @ A.T + X1 + X1.T + W + d * v['E11']
    G12 = Z @ A.T + X1.T + v['E12']
    G13 = B @ X - X1 + d * v['E13']
    G23 = B @ X - X1 + v['E23']
    o = np.zeros((2, 2))
    c = np.zeros((2, 1))
    r = np.zeros((1, 2))
    s = np.zeros((1, 1))
    I2 = np.eye(2)
    rows = [
        [G11, G12, G13, Z, o, o, c, c, c, M, d * beta1 * X1.T],
        [G12.T, -(beta1 - 1) / d * Z, G23, o, Z, o, M, c, c, c, o],
        [G13.T, G23.T, -W + d * v['E33'], o, o, Z, c, delta1 * X.T @ N.T, delta2 * X.T @ N.T, c, o],
        [Z, o, o, -g * I2, o, o, c, c, c, c, o],
        [o, Z, o, o, -g * I2, o, c, c, c, c, o],
        [o, o, Z, o, o, -g * I2, c, c, c, c, o],
        [r, M.T, r, r, r, r, -delta2 * np.eye(1), s, s, s, r],
        [r, r, delta1 * N @ X, r, r, r, s, -delta1 * np.eye(1), s, s, r],
        [r, r, delta2 * N @ X, r, r, r, s, s, -delta2 * np.eye(1), s, r],
        [M.T, r, r, r, r, r, s, s, s, -delta1 * np.eye(1), r],
        [d * beta1 * X1, o, o, o, o, o, c, c, c, c, -d * beta1 * Z],
    ]
    return np.block(rows)


def test_lmi9_assembly_matches_hand_built_m1() -> None:
    rng = np.random.default_rng(1)
    lam, d, beta1, delta1, delta2, h = 0.81, 0.37, 1.7, 3.0, 5.0, 0.6
    vals = _random_values(rng, 1)
    # The printed matrix is symmetric only up to the off-diagonal Gamma's; symmetrise the hand
    # version the same way the module does (exactly what "<< 0" tests).
    hand = _hand_lmi9_m1(vals, lam, d, beta1, delta1, delta2, h)
    hand = 0.5 * (hand + hand.T)
    assert hand.shape == (18, 18)
    variables = make_variables(1)
    for name, var in variables.items():
        var.value = vals[name]
    expr = assemble_lmi9(variables, [[lam]], d, beta1=beta1, delta1=delta1, delta2=delta2, h=h)
    assert expr.shape == (18, 18)
    np.testing.assert_allclose(expr.value, hand, rtol=0, atol=1e-12)
    mats = lmi_blocks_numpy(vals, [[lam]], d, beta1=beta1, delta1=delta1, delta2=delta2, h=h,
                            beta2=7.0)
    np.testing.assert_allclose(mats['lmi9'], hand, rtol=0, atol=1e-12)
    Z, X1, g = vals['Z'], vals['X1'], vals['gamma']
    np.testing.assert_allclose(mats['lmi10'], -Z + vals['E22'], atol=1e-14)
    np.testing.assert_allclose(mats['lmi11'], -Z + 7.0 * g * np.eye(2), atol=1e-14)
    lmi12 = np.block([[-Z, d * X1.T], [d * X1, -Z]])
    np.testing.assert_allclose(mats['lmi12'], lmi12, atol=1e-14)
    E = np.block([[vals['E11'], vals['E12'], vals['E13']],
                  [vals['E12'].T, vals['E22'], vals['E23']],
                  [vals['E13'].T, vals['E23'].T, vals['E33']]])
    np.testing.assert_allclose(mats['lmi13'], 0.5 * (E + E.T), atol=1e-14)


def test_lmi9_is_congruence_and_schur_of_psi() -> None:
    """Schur complement of (9) = diag(Z,Z,Z) (Psi + I/gamma) diag(Z,Z,Z) (the paper's Sec. V)."""
    rng = np.random.default_rng(2)
    m = 2
    k = 2 * m
    D = _random_spd(rng, m, 2.0)          # a non-diagonal D on purpose
    d, beta1, delta1, delta2, h = 0.2, 1.7, 3.0, 0.7, 0.9
    vals = _random_values(rng, m)
    L = lmi_blocks_numpy(vals, D, d, beta1=beta1, delta1=delta1, delta2=delta2, h=h)['lmi9']
    assert L.shape == (7 * k + 4 * m,) * 2
    top = 3 * k
    Sa, Sb, Sc = L[:top, :top], L[:top, top:], L[top:, top:]
    schur = Sa - Sb @ np.linalg.solve(Sc, Sb.T)
    Z = vals['Z']
    ZZZ = np.kron(np.eye(3), Z)
    psi = psi_matrix(vals, D, d, beta1=beta1, delta1=delta1, delta2=delta2, h=h)
    expected = ZZZ @ (psi + np.eye(top) / vals['gamma']) @ ZZZ
    np.testing.assert_allclose(schur, expected, rtol=1e-9, atol=1e-9 * np.abs(expected).max())


def test_fact1_psi_bounds_exact_uncertainty_and_witness_identity() -> None:
    rng = np.random.default_rng(3)
    m = 2
    D = _random_spd(rng, m)
    for trial in range(5):
        vals = _random_values(rng, m)
        d, h = float(rng.uniform(0.05, 1.0)), float(rng.uniform(0.1, 3.0))
        psi = psi_matrix(vals, D, d, h=h, delta1=2.0, delta2=0.5)
        F = rng.standard_normal((m, m))
        F /= np.linalg.norm(F, 2)
        psi_f = psi_matrix(vals, D, d, h=h, delta1=2.0, delta2=0.5, F=F)
        assert np.linalg.eigvalsh(psi - psi_f).min() > -1e-9 * np.abs(psi).max()
        # (N2) identity, for arbitrary (infeasible) values: lhs - d xi^T E xi == 0.
        w = neutral_witness(vals, D, d, h=h, a=rng.standard_normal(m))
        scale = abs(w['psi_term']) + abs(w['integral_term']) + abs(d * w['e_term'])
        assert abs(w['residual']) < 1e-10 * scale


def test_necessary_conditions() -> None:
    nc = necessary_conditions(0.43, **{k: PAPER[k] for k in ('beta1', 'beta2', 'h')})
    assert nc['d_bound'] == pytest.approx(0.7 / 260.0)
    assert nc['n1'] is False and nc['n2'] is False and nc['holds'] is False
    assert necessary_conditions(0.43, beta1=1.7, beta2=0.01, h=10.0)['holds'] is True
    assert necessary_conditions(0.1, beta2=0.0, h=2.0)['d_bound'] == math.inf


def test_printed_set_infeasible_both_solvers() -> None:
    clarabel = LmiProblem('planar')
    scs = LmiProblem('planar', solver='SCS')
    for d in (0.001, 0.01, 0.1, 0.43):
        res = clarabel.solve(d, **PAPER)
        assert res.status == 'infeasible', (d, res.status)
        assert not res.feasible
    for d in (0.1, 0.43):     # SCS at d = 0.001 needs ~20000 iterations: not here
        res = scs.solve(d, **PAPER)
        assert res.status == 'infeasible', (d, res.status)
        assert not res.feasible
    d_max, solves, seconds, statuses = max_delay('planar', **PAPER)
    assert d_max is None and solves == 0   # (N2) fails: no solve needed


def test_printed_set_max_margin_negative() -> None:
    prob = LmiProblem('planar', margin=True)          # bound 100 (the max_margin default)
    res = prob.solve_margin(0.43, **PAPER)
    assert res.status == 'optimal'
    assert res.t == pytest.approx(-0.03848, abs=2e-4)
    # The recomputed certificate confirms the violation is real (lambda_max(9) = -t* > 0).
    assert res.certificate['lmi9'] == pytest.approx(-res.t, abs=1e-5)
    scs = max_margin(0.43, 'planar', **PAPER, solver='SCS')
    assert scs.t == pytest.approx(res.t, abs=1e-5)
    # Independent of the normalisation bound (the optimum is interior).
    assert max_margin(0.43, 'planar', **PAPER, bound=1.0).t == pytest.approx(res.t, abs=1e-5)
    # (N2) with the repaired beta2 but the printed h = 0.1: still infeasible.
    worse = prob.solve_margin(0.43, **{**REPAIRED, 'h': 0.1})
    assert worse.t is not None and worse.t < -1e-3


def test_n2_boundary_h_equal_one() -> None:
    """h = 1 (F = -I opens the loop) is infeasible; h = 1.19 is feasible at small d."""
    prob = LmiProblem('planar')
    design = dict(beta1=1.7, beta2=0.01, delta1=1.0, delta2=0.1)
    assert not prob.solve(1e-3, h=1.0, **design).feasible
    assert prob.solve(1e-3, h=1.19, **design).feasible


def test_n1_bound_respected() -> None:
    design = dict(beta1=1.7, beta2=0.1, delta1=100.0, delta2=100.0, h=10.0)
    res = max_delay('planar', **design)
    assert res.d_max is not None
    assert res.d_max < 0.7 / 0.1
    prob = LmiProblem('planar')
    design_n1 = {**design, 'beta2': 300.0, 'h': 1000.0}   # bound 2.33 ms
    assert not prob.solve(1.01 * 0.7 / 300.0, **design_n1).feasible


def test_repaired_set_dmax_and_certificate() -> None:
    res = max_delay('planar', **REPAIRED, tol=1e-3)
    assert res.d_max == pytest.approx(REPAIRED_DMAX, abs=2e-3)
    assert all(ok == (d <= res.d_max) for d, _, ok in res.statuses)   # monotone in d
    best = res.best
    assert best is not None and best.feasible and best.status == 'optimal'
    # Recompute the certificate independently from the returned variables.
    cert = certificate(best.values, 'planar', best.d, **REPAIRED)
    for name in LMI_NAMES:
        assert cert[name] < 0, name
        assert cert[name] == pytest.approx(best.certificate[name], abs=1e-12)
    assert best.worst_margin > 0.5e-6
    np.testing.assert_allclose(best.K @ best.Z, best.values['X'], atol=1e-10)
    # The 3-D model has the same distinct inertias: same d_max.
    res3 = max_delay('3d', **REPAIRED, tol=1e-3)
    assert res3.d_max == pytest.approx(res.d_max, abs=1e-9)


def test_synthesised_gain_survives_its_delay() -> None:
    """A certified K keeps e' = A e + c B K e(t-d) stable at the design d for c in 1 +- 1/h."""
    d = 0.43
    res = synthesize(d, 'planar', **REPAIRED)
    assert res.feasible
    A, B, _, _ = system_matrices('planar', REPAIRED['h'])
    for c in (1.0 - 1.0 / REPAIRED['h'], 1.0, 1.0 + 1.0 / REPAIRED['h']):
        assert exact_delay_margin(A, c * B @ res.K) > d


def test_non_diagonal_inertia_reduced_matches_full() -> None:
    rng = np.random.default_rng(5)
    D = _random_spd(rng, 2, 1.5)
    design = dict(beta1=1.7, beta2=0.01, delta1=1.0, delta2=1.0, h=10.0)
    reduced = LmiProblem(D)
    full = LmiProblem(D, structure='full')
    assert reduced.n_blocks == 2 and full.n_blocks == 1
    for d in (0.2, 0.5, 0.7):
        r, f = reduced.solve(d, **design), full.solve(d, **design)
        assert r.feasible == f.feasible, (d, r.status, f.status)
    assert reduced.solve(0.2, **design).feasible


@pytest.mark.slow
def test_planar_full_problem_agrees_with_reduced() -> None:
    full = LmiProblem('planar', structure='full')
    assert full.solve(0.50, **REPAIRED).feasible
    assert not full.solve(0.52, **REPAIRED).feasible


def test_scs_cross_check_repaired() -> None:
    scs = LmiProblem('planar', solver='SCS')
    ok = scs.solve(0.3, **REPAIRED)
    assert ok.status == 'optimal' and ok.feasible
    bad = scs.solve(0.6, **REPAIRED)
    assert bad.status == 'infeasible' and not bad.feasible


def test_feasibility_map_small() -> None:
    fm = feasibility_map([0.01], [0.1, 10.0], delta1=100.0, delta2=100.0)
    assert fm.d_max.shape == (1, 2)
    assert math.isnan(fm.d_max[0, 0])
    assert fm.d_max[0, 1] == pytest.approx(REPAIRED_DMAX, abs=2e-3)


def test_bad_inputs() -> None:
    with pytest.raises(LmiError):
        LmiProblem(np.diag([1.0, 0.0]))            # singular D (the 'zz' inertia fill)
    with pytest.raises(LmiError):
        LmiProblem([[1.0, 2.0], [0.0, 1.0]])       # not symmetric
    with pytest.raises(ValueError):
        synthesize(0.0)
    with pytest.raises(ValueError):
        synthesize(0.1, beta1=1.0)
    with pytest.raises(ValueError):
        lmi_blocks_numpy({'Z': np.eye(3)}, 'planar', 0.1)
