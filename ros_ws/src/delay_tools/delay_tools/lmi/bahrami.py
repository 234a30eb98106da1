"""LMIs (9)-(13) of Bahrami & Namvar (Theorem 1) for the non-minimal arm model, in cvxpy.

The error system (17) is ``e' = A e + (B + dB) K e(t-d) + B w`` with ``e = [pi~; v~]`` (k = 2m),
``A = [[0, I], [0, 0]]`` (k x k), ``B = [0; I]`` (k x m), ``dB = M F N``, ``M = B D^-1``,
``N = h^-1 D`` and ``F^T F <= I``.  Theorem 1 asks for Z, W, E11, E22, E33 > 0, gamma > 0 and free
X, X1, E12, E13, E23 (all k x k except X, m x k) with

* (9)  the 11 x 11 block matrix printed in the paper < 0,
* (10) -Z + E22 < 0,
* (11) -Z + beta2 gamma I < 0,
* (12) [[-Z, d X1^T], [d X1, -Z]] < 0,
* (13) E = [[E11, E12, E13], [*, E22, E23], [*, *, E33]] > 0,

and then K = X Z^-1.  Every strict inequality is imposed with a margin ``eps`` (``<< -eps I``),
and so are the positivity conditions (``Z >> eps I`` ...).

Where the Gamma blocks come from (paper Sec. V, checked here and in the tests)
------------------------------------------------------------------------------
Psi of (32) has, with P > 0, Q > 0, H free and the delta-bounds (30) of Fact 1::

    L11 = P(A+H) + (A+H)^T P + beta1 d H^T P H + Q + d P E11 P + PMM^T P / delta1
    L12 = (A+H)^T P + P E12 P
    L13 = P(BK - H) + d P E13 P
    L22 = -(beta1-1) P / d + P M M^T P / delta2
    L23 = P(BK - H) + P E23 P
    L33 = d P E33 P - Q + (delta1 + delta2) K^T N^T N K

Require Psi < -eps I with eps = 1/gamma.  Congruence with diag(Z, Z, Z), Z = P^-1, and the
substitutions X = K Z, X1 = H Z, W = Z Q Z give Z L_ij Z + (1/gamma) Z Z < 0 with::

    Z L11 Z = AZ + ZA^T + X1 + X1^T + W + d E11        (= Gamma11)
              + beta1 d X1^T Z^-1 X1 + M M^T / delta1
    Z L12 Z = Z A^T + X1^T + E12                       (= Gamma12)
    Z L13 Z = B X - X1 + d E13                         (= Gamma13)
    Z L22 Z = -(beta1-1) Z / d + M M^T / delta2
    Z L23 Z = B X - X1 + E23                           (= Gamma23)
    Z L33 Z = -W + d E33 + (delta1 + delta2) X^T N^T N X

Each leftover quadratic term is one Schur complement of (9): Z Z / gamma three times (rows 4-6,
-gamma I), M M^T / delta2 (row 7), delta1 X^T N^T N X and delta2 X^T N^T N X (rows 8, 9, entries
delta_i N X against -delta_i I), M M^T / delta1 (row 10) and (d beta1 X1)^T (d beta1 Z)^-1
(d beta1 X1) = d beta1 X1^T Z^-1 X1 (row 11).  So the printed Gamma11..Gamma23 are exactly the
congruence of the printed Lambda's; nothing is reinterpreted.  (10) is Z(-P + P E22 P)Z < 0 and
(12) is diag(Z, Z) (35) diag(Z, Z).

Necessary conditions (proved here, checked numerically in the tests)
--------------------------------------------------------------------
(N1) ``d < (beta1 - 1) / beta2``.  The (2,2) block of (9) with its Schur partner (row 5) gives
     -(beta1-1) P/d + P M M^T P/delta2 + (1/gamma) I < 0; along the top eigenvector of P (eigenvalue
     p) this needs 1/gamma < (beta1-1) p / d, while (11) is Z > beta2 gamma I, i.e. 1/gamma > beta2 p.
(N2) ``h > 1``, for every d > 0, every D and every beta's and delta's.  Fact 1 makes Psi >= Psi_F
     for every admissible F, where Psi_F has the exact terms of dB = M F N instead of the
     delta-bounds.  F = -h I is admissible iff h <= 1 and gives dB K = -B K: the loop is opened
     (c = 0 in e' = A e + c B K e(t-d)).  For e0 = [a; 0] (so A e0 = 0), eta = [e0; d H e0; e0] and
     xi = [P e0; P H e0; P e0] the Lambda's above give the identity (see
     :func:`neutral_witness`)::

         eta^T Psi_F eta + d (H e0)^T (-P + P E22 P) (H e0) = d xi^T E xi.

     (9) makes the first term < -|eta|^2/gamma < 0, (10) makes the second <= 0, (13) makes the right
     side > 0: a contradiction.  The paper's h = 0.1 therefore makes (9)-(13) infeasible for every
     d > 0, whatever beta1, beta2, delta1, delta2; physically, ||F|| <= 1 with h <= 1 lets the
     uncertainty cancel the whole feedback, which no K survives.
     For the Sec. VI arm, sup ||J^+T dJ^T|| = 0.8339 (:func:`uncertainty_norm_bound`), so
     ||F|| <= 1 for every tracking error needs h <= 1.199: the theorem is usable globally only for
     1 < h <= 1.199 (larger h makes it a local result, valid while ||J^+T dJ^T|| <= 1/h).

Structure used to solve fast (exact, not an approximation)
----------------------------------------------------------
With D = U diag(lam) U^T (orthogonal U) and T = diag(U, U): T^T A T = A, T^T B U = B,
T^T M U = B diag(lam)^-1 and U^T N U = diag(lam)/h, so congruence of (9)-(13) by
diag(T, ..., U, ..., T) maps the problem for D to the problem for diag(lam) with variables
T^T Z T, U^T X T, ... (eigenvalues, hence margins, unchanged).  For diagonal D the problem is
invariant under the sign flips e_j -> -e_j of one generalised coordinate (pi_j, v_j) together with
u_j -> -u_j; averaging a feasible point over that group (the LMIs are convex) gives a feasible
point in which every variable is block diagonal per coordinate, and the LMIs then split into m
independent 2-state problems (k = 2, m = 1, size 18) that share only the scalar gamma.  Coordinates
with equal lam_j give identical blocks, so only the distinct eigenvalues of D are solved for
(4 blocks for the Sec. VI arm, planar or '3d' isotropic alike).  ``structure='full'`` solves the
dense problem as printed instead (used to cross-check).  The returned variables and the
certificate are always full size, in the original coordinates, recomputed in numpy.

Every design value is a cvxpy ``Parameter`` (DPP), so :class:`LmiProblem` compiles once and a
bisection or a feasibility map only re-solves (cvxpy issue 2788: solver settings are fixed per
:class:`LmiProblem`, so re-solves cannot silently keep stale settings).
"""

from __future__ import annotations

import math
import time
import warnings
from dataclasses import dataclass, field, replace
from typing import Any, Iterator, Literal, Mapping, Sequence, Union

import cvxpy as cp
import numpy as np
from numpy.typing import ArrayLike, NDArray

from delay_tools.errors import LmiArgumentError, LmiError

FloatArray = NDArray[np.float64]

#: The paper's design parameters (Sec. VI).
PAPER_BETA1 = 1.7
PAPER_BETA2 = 260.0
PAPER_DELTA1 = 100.0
PAPER_DELTA2 = 100.0
PAPER_H = 0.1
#: A parameter set for which the LMIs are feasible (found by the feasibility map): only beta2,
#: h and the deltas changed. h = 10 makes the uncertainty bound |F| <= 1 hold only locally.
REPAIRED: dict[str, Any] = {'beta1': 1.7, 'beta2': 0.01, 'delta1': 1.0, 'delta2': 1.0, 'h': 10.0}
#: Strictness margin: every "< 0" is imposed as "<= -eps I" and every "> 0" as ">= eps I".
#: 1e-6 is 100x the solvers' feasibility tolerance (Clarabel 1e-8 relative) yet far below every
#: entry scale of the problem (D ~ 0.4 .. 2.24, delta = 100), so it does not change a verdict
#: except at the very edge of the feasible set.
DEFAULT_EPS = 1e-6

Structure = Literal['reduced', 'full']
ModelSpec = Union[ArrayLike, Literal['planar', '3d']]

#: Names of the decision variables of Theorem 1.
SYM_NAMES = ('Z', 'W', 'E11', 'E22', 'E33')
FREE_SQUARE_NAMES = ('X1', 'E12', 'E13', 'E23')
LMI_NAMES = ('lmi9', 'lmi10', 'lmi11', 'lmi12', 'lmi13')
_OK_STATUSES = ('optimal', 'optimal_inaccurate')


@dataclass(frozen=True)
class Design:
    """Design parameters of Theorem 1 (defaults: the paper's Sec. VI values)."""

    beta1: float = PAPER_BETA1
    beta2: float = PAPER_BETA2
    delta1: float = PAPER_DELTA1
    delta2: float = PAPER_DELTA2
    h: float = PAPER_H
    eps: float = DEFAULT_EPS

    def __post_init__(self) -> None:
        for name in ('beta1', 'beta2', 'delta1', 'delta2', 'h', 'eps'):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value)):
                raise LmiArgumentError(f'{name} must be a finite number, got {value!r}')
        if self.beta1 <= 1.0:
            raise LmiArgumentError(f'beta1 must be > 1 (Theorem 1), got {self.beta1}')
        if self.beta2 < 0.0:
            raise LmiArgumentError(f'beta2 must be >= 0, got {self.beta2}')
        for name in ('delta1', 'delta2', 'h'):
            if getattr(self, name) <= 0.0:
                raise LmiArgumentError(f'{name} must be > 0, got {getattr(self, name)}')
        if self.eps < 0.0:
            raise LmiArgumentError(f'eps must be >= 0, got {self.eps}')

    def as_dict(self) -> dict[str, float]:
        """The parameters as a plain dict (for gains files)."""
        return {k: float(getattr(self, k)) for k in ('beta1', 'beta2', 'delta1', 'delta2', 'h', 'eps')}


def _design(beta1: float, beta2: float, delta1: float, delta2: float, h: float,
            eps: float) -> Design:
    return Design(beta1=float(beta1), beta2=float(beta2), delta1=float(delta1),
                  delta2=float(delta2), h=float(h), eps=float(eps))


def _check_delay(d: float) -> float:
    d = float(d)
    if not (math.isfinite(d) and d > 0.0):
        raise LmiArgumentError(f'delay d must be a finite number > 0 s (the LMIs contain 1/d), got {d}')
    return d


# ----------------------------------------------------------------------------------------------
# Model matrices
# ----------------------------------------------------------------------------------------------

def arm_inertia(variant: Literal['planar', '3d'] = 'planar', *,
                inertia_fill: Literal['isotropic', 'zz'] = 'isotropic') -> FloatArray:
    """Non-minimal inertia D of the paper's Sec. VI arm (delay_plant.arm2dof), shape (m, m)."""
    from delay_plant.arm2dof import Arm2DofParams, nonminimal_inertia

    return nonminimal_inertia(Arm2DofParams(), variant=variant, inertia_fill=inertia_fill)


def inertia_matrix(D: ModelSpec) -> FloatArray:
    """Validate D (or build it from ``'planar'`` / ``'3d'``): symmetric positive definite (m, m).

    Raises:
        LmiError: D is not square, not symmetric, or not positive definite (M = B D^-1 needs D^-1;
            the ``'zz'`` inertia fill of the 3-D model is singular and is refused here).
    """
    if isinstance(D, str):
        if D not in ('planar', '3d'):
            raise LmiError(f"model must be an array, 'planar' or '3d', got {D!r}")
        return arm_inertia(D)  # type: ignore[arg-type]
    arr = np.atleast_2d(np.asarray(D, dtype=np.float64))
    if arr.ndim != 2 or arr.shape[0] != arr.shape[1] or arr.shape[0] == 0:
        raise LmiError(f'D must be a non-empty square matrix, got shape {arr.shape}')
    if not np.all(np.isfinite(arr)):
        raise LmiError('D must be finite')
    if not np.allclose(arr, arr.T, rtol=1e-12, atol=1e-12 * max(1.0, np.abs(arr).max())):
        raise LmiError('D must be symmetric')
    lam_min = float(np.linalg.eigvalsh(arr).min())
    if lam_min <= 1e-12 * max(1.0, np.abs(arr).max()):
        raise LmiError(f'D must be positive definite (M = B D^-1), smallest eigenvalue {lam_min:g}')
    return arr


def system_matrices(D: ModelSpec, h: float = PAPER_H) -> tuple[FloatArray, FloatArray, FloatArray,
                                                               FloatArray]:
    """A (k x k), B (k x m), M = B D^-1 (k x m), N = D / h (m x m) of the error system (17)-(19)."""
    Dm = inertia_matrix(D)
    if not (math.isfinite(h) and h > 0):
        raise LmiArgumentError(f'h must be a finite number > 0, got {h}')
    m = Dm.shape[0]
    A = np.zeros((2 * m, 2 * m))
    A[:m, m:] = np.eye(m)
    B = np.vstack((np.zeros((m, m)), np.eye(m)))
    M = B @ np.linalg.inv(Dm)
    N = Dm / h
    return A, B, M, N


# ----------------------------------------------------------------------------------------------
# LMI assembly (one block builder, numpy or cvxpy)
# ----------------------------------------------------------------------------------------------

@dataclass
class _Coeffs:
    """Scalar coefficients of (9)-(13); floats for numpy, cvxpy Parameters for the solver."""

    d: Any            # d
    a: Any            # (beta1 - 1) / d
    b: Any            # d * beta1
    beta2: Any
    delta1: Any
    delta2: Any
    n1: Any           # delta1 / h   (delta1 N X = n1 D X)
    n2: Any           # delta2 / h
    eps: Any


def _coeff_values(d: float, design: Design) -> dict[str, float]:
    return {'d': d, 'a': (design.beta1 - 1.0) / d, 'b': d * design.beta1, 'beta2': design.beta2,
            'delta1': design.delta1, 'delta2': design.delta2, 'n1': design.delta1 / design.h,
            'n2': design.delta2 / design.h, 'eps': design.eps}


def _lmi9_rows(v: Mapping[str, Any], Dm: FloatArray, c: _Coeffs) -> list[list[Any]]:
    """The 11 x 11 blocks of (9), exactly as printed (upper and lower triangles both given)."""
    m = Dm.shape[0]
    k = 2 * m
    A = np.zeros((k, k))
    A[:m, m:] = np.eye(m)
    B = np.vstack((np.zeros((m, m)), np.eye(m)))
    M = B @ np.linalg.inv(Dm)
    Ik, Im = np.eye(k), np.eye(m)
    Z, W, X, X1, g = v['Z'], v['W'], v['X'], v['X1'], v['gamma']
    E11, E33, E12, E13, E23 = v['E11'], v['E33'], v['E12'], v['E13'], v['E23']
    d = c.d
    G11 = A @ Z + Z @ A.T + X1 + X1.T + W + d * E11
    G12 = Z @ A.T + X1.T + E12
    G13 = B @ X - X1 + d * E13
    G23 = B @ X - X1 + E23
    NX1 = c.n1 * (Dm @ X)          # delta1 N X  (m x k)
    NX2 = c.n2 * (Dm @ X)          # delta2 N X
    O = np.zeros((k, k))
    Okm = np.zeros((k, m))
    Omk = np.zeros((m, k))
    Omm = np.zeros((m, m))
    gI = g * Ik
    return [
        [G11, G12, G13, Z, O, O, Okm, Okm, Okm, M, c.b * X1.T],
        [G12.T, -c.a * Z, G23, O, Z, O, M, Okm, Okm, Okm, O],
        [G13.T, G23.T, -W + d * E33, O, O, Z, Okm, NX1.T, NX2.T, Okm, O],
        [Z, O, O, -gI, O, O, Okm, Okm, Okm, Okm, O],
        [O, Z, O, O, -gI, O, Okm, Okm, Okm, Okm, O],
        [O, O, Z, O, O, -gI, Okm, Okm, Okm, Okm, O],
        [Omk, M.T, Omk, Omk, Omk, Omk, -c.delta2 * Im, Omm, Omm, Omm, Omk],
        [Omk, Omk, NX1, Omk, Omk, Omk, Omm, -c.delta1 * Im, Omm, Omm, Omk],
        [Omk, Omk, NX2, Omk, Omk, Omk, Omm, Omm, -c.delta2 * Im, Omm, Omk],
        [M.T, Omk, Omk, Omk, Omk, Omk, Omm, Omm, Omm, -c.delta1 * Im, Omk],
        [c.b * X1, O, O, O, O, O, Okm, Okm, Okm, Okm, -c.b * Z],
    ]


def _lmi_matrices(v: Mapping[str, Any], Dm: FloatArray, c: _Coeffs, *, backend: str) -> dict[str, Any]:
    """LMIs (9)-(12) in their "< 0" form and E of (13) (a "> 0" form), not yet symmetrised."""
    k = 2 * Dm.shape[0]
    block = cp.bmat if backend == 'cvxpy' else np.block
    Z, X1, g = v['Z'], v['X1'], v['gamma']
    E11, E22, E33, E12, E13, E23 = (v[n] for n in ('E11', 'E22', 'E33', 'E12', 'E13', 'E23'))
    return {
        'lmi9': block(_lmi9_rows(v, Dm, c)),
        'lmi10': -Z + E22,
        'lmi11': -Z + c.beta2 * g * np.eye(k),
        'lmi12': block([[-Z, c.d * X1.T], [c.d * X1, -Z]]),
        'lmi13': block([[E11, E12, E13], [E12.T, E22, E23], [E13.T, E23.T, E33]]),
    }


def make_variables(m: int) -> dict[str, Any]:
    """cvxpy decision variables of Theorem 1 for m generalised coordinates (k = 2m)."""
    if m < 1:
        raise LmiArgumentError(f'm must be >= 1, got {m}')
    k = 2 * m
    v: dict[str, Any] = {n: cp.Variable((k, k), symmetric=True, name=n) for n in SYM_NAMES}
    v.update({n: cp.Variable((k, k), name=n) for n in FREE_SQUARE_NAMES})
    v['X'] = cp.Variable((m, k), name='X')
    v['gamma'] = cp.Variable(name='gamma')
    return v


def _sym(expr: Any) -> Any:
    return (expr + expr.T) / 2


def assemble_lmi9(variables: Mapping[str, Any], D: ModelSpec, d: float, *,
                  beta1: float = PAPER_BETA1, delta1: float = PAPER_DELTA1,
                  delta2: float = PAPER_DELTA2, h: float = PAPER_H) -> cp.Expression:
    """LMI (9) as a symmetrised cvxpy expression (the printed 11 x 11 block matrix).

    Args:
        variables: cvxpy variables as from :func:`make_variables` (or any cvxpy expressions of the
            right shapes): Z, W, E11, E33, X1, E12, E13, E23 (k x k), X (m x k), gamma (scalar).
        D: generalised inertia (m x m, symmetric positive definite) or ``'planar'`` / ``'3d'``.
        d: delay, s (> 0).
        beta1, delta1, delta2, h: design parameters (beta2 does not enter (9)).

    Returns:
        Symmetric expression of size (7k + 4m) x (7k + 4m); the LMI is ``expr << 0``.
    """
    Dm = inertia_matrix(D)
    design = replace(Design(), beta1=beta1, delta1=delta1, delta2=delta2, h=h)
    c = _Coeffs(**_coeff_values(_check_delay(d), design))
    return _sym(cp.bmat(_lmi9_rows(variables, Dm, c)))


def lmi_blocks_numpy(values: Mapping[str, Any], D: ModelSpec, d: float, *,
                     beta1: float = PAPER_BETA1, beta2: float = PAPER_BETA2,
                     delta1: float = PAPER_DELTA1, delta2: float = PAPER_DELTA2,
                     h: float = PAPER_H) -> dict[str, FloatArray]:
    """Numpy matrices of (9)-(13) at given variable values (for certificates).

    Returns:
        ``{'lmi9', 'lmi10', 'lmi11', 'lmi12'}``: the symmetric matrices that must be < 0;
        ``'lmi13'``: E (3k x 3k), which must be > 0.
    """
    Dm = inertia_matrix(D)
    vals = _numpy_values(values, Dm.shape[0])
    design = _design(beta1, beta2, delta1, delta2, h, 0.0)
    c = _Coeffs(**_coeff_values(_check_delay(d), design))
    mats = _lmi_matrices(vals, Dm, c, backend='numpy')
    return {name: 0.5 * (mat + mat.T) for name, mat in mats.items()}


def _numpy_values(values: Mapping[str, Any], m: int) -> dict[str, Any]:
    k = 2 * m
    shapes = {n: (k, k) for n in SYM_NAMES + FREE_SQUARE_NAMES}
    shapes['X'] = (m, k)
    out: dict[str, Any] = {}
    for name, shape in shapes.items():
        if name not in values:
            raise LmiArgumentError(f'missing variable {name}')
        arr = np.asarray(values[name], dtype=np.float64)
        if arr.shape != shape:
            raise LmiArgumentError(f'variable {name} must have shape {shape}, got {arr.shape}')
        out[name] = arr
    out['gamma'] = float(np.asarray(values['gamma'], dtype=np.float64).reshape(()))
    return out


def certificate(values: Mapping[str, Any], D: ModelSpec, d: float, *,
                beta1: float = PAPER_BETA1, beta2: float = PAPER_BETA2,
                delta1: float = PAPER_DELTA1, delta2: float = PAPER_DELTA2,
                h: float = PAPER_H) -> dict[str, float]:
    """Largest eigenvalue of each condition in its "< 0" form, recomputed in numpy.

    Returns:
        ``lmi9`` .. ``lmi12``: lambda_max of (9)-(12); ``lmi13``: lambda_max(-E); ``Z``, ``W``,
        ``E11``, ``E22``, ``E33``: lambda_max(-V); ``gamma``: -gamma.  All < 0 <=> Theorem 1 holds
        at these values; the margin of DESIGN.md section 7 is minus each number.
    """
    mats = lmi_blocks_numpy(values, D, d, beta1=beta1, beta2=beta2, delta1=delta1,
                            delta2=delta2, h=h)
    cert = {name: float(np.linalg.eigvalsh(mats[name]).max()) for name in LMI_NAMES[:4]}
    cert['lmi13'] = float(-np.linalg.eigvalsh(mats['lmi13']).min())
    for name in SYM_NAMES:
        sym = np.asarray(values[name], dtype=np.float64)
        cert[name] = float(-np.linalg.eigvalsh(0.5 * (sym + sym.T)).min())
    cert['gamma'] = -float(np.asarray(values['gamma']).reshape(()))
    return cert


# ----------------------------------------------------------------------------------------------
# Paper-side checks: Psi of (32), the exact-F Psi, and the witness of (N2)
# ----------------------------------------------------------------------------------------------

def psi_matrix(values: Mapping[str, Any], D: ModelSpec, d: float, *, beta1: float = PAPER_BETA1,
               delta1: float = PAPER_DELTA1, delta2: float = PAPER_DELTA2, h: float = PAPER_H,
               F: ArrayLike | None = None) -> FloatArray:
    """Psi of (32) in P coordinates (3k x 3k) from Theorem-1 variables.

    P = Z^-1, K = X P, H = X1 P, Q = P W P.  With ``F=None`` the delta-bounds (30) are used (the
    paper's Psi); with an m x m ``F`` the exact uncertainty terms of dB = M F N are used instead
    (Psi_F, the matrix Fact 1 bounds: Psi_F <= Psi whenever F^T F <= I).
    """
    Dm = inertia_matrix(D)
    m = Dm.shape[0]
    v = _numpy_values(values, m)
    d = _check_delay(d)
    A, B, M, N = system_matrices(Dm, h)
    P = np.linalg.inv(v['Z'])
    K, H, Q = v['X'] @ P, v['X1'] @ P, P @ v['W'] @ P
    PE = {n: P @ v[n] @ P for n in ('E11', 'E12', 'E13', 'E22', 'E23', 'E33')}
    AH = A + H
    L11 = P @ AH + AH.T @ P + beta1 * d * H.T @ P @ H + Q + d * PE['E11']
    L12 = AH.T @ P + PE['E12']
    L22 = -(beta1 - 1.0) / d * P
    L33 = d * PE['E33'] - Q
    if F is None:
        Bc = B
        L11 = L11 + P @ M @ M.T @ P / delta1
        L22 = L22 + P @ M @ M.T @ P / delta2
        L33 = L33 + (delta1 + delta2) * K.T @ N.T @ N @ K
    else:
        Fm = np.asarray(F, dtype=np.float64)
        if Fm.shape != (m, m):
            raise LmiArgumentError(f'F must have shape {(m, m)}, got {Fm.shape}')
        Bc = B + M @ Fm @ N
    L13 = P @ (Bc @ K - H) + d * PE['E13']
    L23 = P @ (Bc @ K - H) + PE['E23']
    psi = np.block([[L11, L12, L13], [L12.T, L22, L23], [L13.T, L23.T, L33]])
    return 0.5 * (psi + psi.T)


def neutral_witness(values: Mapping[str, Any], D: ModelSpec, d: float, *,
                    beta1: float = PAPER_BETA1, h: float = PAPER_H,
                    a: ArrayLike | None = None) -> dict[str, float]:
    """The three terms of the identity behind necessary condition (N2) (module docstring).

    With F = -h I (admissible iff h <= 1), e0 = [a; 0], eta = [e0; d H e0; e0] and
    xi = [P e0; P H e0; P e0]::

        psi_term + integral_term == d * e_term        (an identity, for ANY values)

    where psi_term = eta^T Psi_F eta, integral_term = d (H e0)^T (-P + P E22 P) (H e0) and
    e_term = xi^T E xi.  If (9), (10), (13) held, psi_term < 0, integral_term <= 0 and e_term > 0.

    Returns:
        dict with ``psi_term``, ``integral_term``, ``e_term``, ``residual`` (lhs - rhs) and
        ``psi_bound`` = -|eta|^2 / gamma (what (9) would force psi_term below).
    """
    Dm = inertia_matrix(D)
    m = Dm.shape[0]
    v = _numpy_values(values, m)
    d = _check_delay(d)
    F = -h * np.eye(m)
    psi_f = psi_matrix(v, Dm, d, beta1=beta1, h=h, F=F)
    P = np.linalg.inv(v['Z'])
    H = v['X1'] @ P
    av = np.ones(m) if a is None else np.asarray(a, dtype=np.float64).reshape(m)
    e0 = np.concatenate((av, np.zeros(m)))
    eta = np.concatenate((e0, d * H @ e0, e0))
    xi = np.concatenate((P @ e0, P @ H @ e0, P @ e0))
    E = np.block([[v['E11'], v['E12'], v['E13']], [v['E12'].T, v['E22'], v['E23']],
                  [v['E13'].T, v['E23'].T, v['E33']]])
    He = H @ e0
    psi_term = float(eta @ psi_f @ eta)
    integral_term = float(d * He @ (-P + P @ v['E22'] @ P) @ He)
    e_term = float(xi @ (0.5 * (E + E.T)) @ xi)
    return {'psi_term': psi_term, 'integral_term': integral_term, 'e_term': e_term,
            'residual': psi_term + integral_term - d * e_term,
            'psi_bound': -float(eta @ eta) / v['gamma']}


def necessary_conditions(d: float, *, beta1: float = PAPER_BETA1, beta2: float = PAPER_BETA2,
                         h: float = PAPER_H) -> dict[str, Any]:
    """Necessary conditions (N1) d < (beta1-1)/beta2 and (N2) h > 1 for (9)-(13) to be feasible.

    Returns:
        ``d_bound`` ((beta1-1)/beta2, inf if beta2 = 0), ``n1`` and ``n2`` (booleans) and ``holds``
        (both).  If ``holds`` is False the LMIs are infeasible; True decides nothing.
    """
    d = _check_delay(d)
    d_bound = math.inf if beta2 == 0 else (beta1 - 1.0) / beta2
    n1 = d < d_bound
    n2 = h > 1.0
    return {'d_bound': d_bound, 'n1': n1, 'n2': n2, 'holds': n1 and n2}


def uncertainty_norm_bound(*, variant: Literal['planar', '3d'] = 'planar', grid: int = 41,
                           refine: bool = True) -> float:
    """sup over q, q_r of ||J^+(q)^T (J(q_r) - J(q))^T|| for the Sec. VI arm.

    F = h J^+T dJ^T needs F^T F <= I, so h <= 1 / (this bound) is the largest h for which the
    theorem covers every tracking error; with (N2) h > 1 the theorem's usable window is
    1 < h <= 1 / bound.  Exhaustive grid over the 4 angles (``grid`` points each, vectorised:
    ||J^+T dJ^T||^2 = lambda_max((J^T J)^-1 dJ^T dJ), a 2 x 2 eigenvalue), then Nelder-Mead from
    the best grid point.
    """
    from scipy.optimize import minimize

    from delay_plant.arm2dof import Arm2DofParams, nonminimal_jacobian

    params = Arm2DofParams()

    def norm_at(x: FloatArray) -> float:
        J = nonminimal_jacobian(params, x[:2], variant=variant)
        Jr = nonminimal_jacobian(params, x[2:], variant=variant)
        return float(np.linalg.norm(np.linalg.pinv(J).T @ (Jr - J).T, 2))

    angles = np.linspace(-np.pi, np.pi, grid, endpoint=False)
    qs = np.array([(a1, a2) for a1 in angles for a2 in angles])
    Js = np.array([nonminimal_jacobian(params, q, variant=variant) for q in qs])   # (g2, m, 2)
    G = np.linalg.inv(np.einsum('imk,iml->ikl', Js, Js))                           # (J^T J)^-1
    best, best_x = -1.0, np.zeros(4)
    for i in range(len(qs)):
        dJ = Js - Js[i]                                                            # (g2, m, 2)
        S = np.einsum('rmk,rml->rkl', dJ, dJ)
        GS = np.einsum('kl,rlj->rkj', G[i], S)
        tr = GS[:, 0, 0] + GS[:, 1, 1]
        det = GS[:, 0, 0] * GS[:, 1, 1] - GS[:, 0, 1] * GS[:, 1, 0]
        lam = 0.5 * (tr + np.sqrt(np.maximum(tr * tr - 4.0 * det, 0.0)))
        r = int(np.argmax(lam))
        if lam[r] > best * best:
            best = float(math.sqrt(lam[r]))
            best_x = np.concatenate((qs[i], qs[r]))
    if refine:
        res = minimize(lambda x: -norm_at(x), best_x, method='Nelder-Mead',
                       options={'xatol': 1e-10, 'fatol': 1e-13, 'maxiter': 4000})
        best = max(best, -float(res.fun))
    return best


# ----------------------------------------------------------------------------------------------
# Solving
# ----------------------------------------------------------------------------------------------

@dataclass
class LmiResult:
    """Outcome of one solve of (9)-(13).

    ``values`` and ``K`` are full size in the original coordinates (None when the solver returned
    nothing); ``certificate`` is :func:`certificate` of ``values`` (empty when none).
    ``feasible`` means: the solver reported optimal (or optimal_inaccurate) AND the numpy
    certificate is < 0 for every condition.
    """

    d: float
    status: str
    feasible: bool
    K: FloatArray | None
    Z: FloatArray | None
    values: dict[str, Any] | None
    certificate: dict[str, float]
    solver: str
    structure: str
    design: Design
    solve_seconds: float          # wall time of this solve (incl. cvxpy compilation if any)
    solver_seconds: float | None  # the solver's own time
    D: FloatArray = field(repr=False, default_factory=lambda: np.zeros((0, 0)))

    def gains_fields(self) -> dict[str, Any]:
        """Keyword arguments for ``delay_controller.gains.write_gains`` (law lmi_nonminimal).

        The caller adds path, model and joint_names.  ``D`` is stored with K so a controller can
        check it was designed for its model.
        """
        cert: dict[str, Any] = dict(self.certificate)
        cert['ok'] = bool(self.feasible)
        matrices: dict[str, Any] = {'D': self.D}
        if self.K is not None:
            matrices['K'] = self.K
        return {
            'law': 'lmi_nonminimal',
            'delay': self.d,
            'design': {**self.design.as_dict(), 'structure': self.structure},
            'matrices': matrices,
            'scalars': {'d': self.d, 'worst_margin': self.worst_margin}
            if self.certificate else {'d': self.d},
            'solver': {'name': self.solver, 'status': self.status,
                       'seconds': float(self.solve_seconds)},
            'certificate': cert,
        }

    @property
    def margins(self) -> dict[str, float]:
        """-lambda_max of each condition (DESIGN.md section 7: > 0 means satisfied)."""
        return {name: -val for name, val in self.certificate.items()}

    @property
    def worst_margin(self) -> float:
        """min over the conditions of -lambda_max (> 0 iff certified), nan if no values."""
        if not self.certificate:
            return math.nan
        return -max(self.certificate.values())


@dataclass
class MarginResult:
    """Optimum of the maximum-margin problem (:func:`max_margin`)."""

    d: float
    t: float | None                # optimal common margin (> 0 <=> strictly feasible)
    status: str
    bound: float
    values: dict[str, Any] | None
    certificate: dict[str, float]
    solve_seconds: float


def _default_solver_options(solver: str) -> dict[str, Any]:
    if solver == 'CLARABEL':
        # Static regularisation 1e-7 (default 1e-8): with the default, about a third of the
        # infeasible instances end in InsufficientProgress ("solver_error") instead of a clean
        # primal-infeasibility certificate; 1e-7 gave clean verdicts on every instance tried and
        # the same feasible/infeasible split (checked against SCS).
        return {'max_iter': 500, 'static_regularization_constant': 1e-7}
    if solver == 'SCS':
        return {'eps_abs': 1e-8, 'eps_rel': 1e-8, 'max_iters': 50_000}
    return {}


class LmiProblem:
    """Compiled (9)-(13) for one inertia D; design values and d are cvxpy Parameters.

    Build once, then call :meth:`solve` / :meth:`solve_margin` for as many (d, design) points as
    needed: cvxpy compiles on the first solve only (DPP).  Not thread-safe.

    Args:
        D: generalised inertia (m x m, SPD) or ``'planar'`` / ``'3d'`` (the Sec. VI arm).
        structure: ``'reduced'`` (exact reduction to the distinct eigenvalues of D, module
            docstring) or ``'full'`` (the dense problem exactly as printed).
        solver: ``'CLARABEL'`` (default) or ``'SCS'`` (or any installed cvxpy SDP solver).
        solver_options: passed to ``Problem.solve``, on top of the defaults (Clarabel:
            max_iter 500, static_regularization_constant 1e-7; SCS: eps_abs = eps_rel = 1e-8,
            max_iters 5e4).
        margin: build the maximum-margin problem instead (see :func:`max_margin`), with
            normalisation ``bound``.
    """

    def __init__(self, D: ModelSpec = 'planar', *, structure: Structure = 'reduced',
                 solver: str = 'CLARABEL', solver_options: Mapping[str, Any] | None = None,
                 margin: bool = False, bound: float = 100.0) -> None:
        if structure not in ('reduced', 'full'):
            raise LmiArgumentError(f"structure must be 'reduced' or 'full', got {structure!r}")
        if not (math.isfinite(bound) and bound > 0):
            raise LmiArgumentError(f'bound must be a finite number > 0, got {bound}')
        self.D = inertia_matrix(D)
        self.m = self.D.shape[0]
        self.structure = structure
        self.solver = solver.upper()
        if self.solver not in cp.installed_solvers():
            raise LmiError(f'solver {solver!r} is not installed (have {cp.installed_solvers()})')
        self.solver_options = dict(_default_solver_options(self.solver))
        self.solver_options.update(solver_options or {})
        self.margin = margin
        self.bound = float(bound)
        self._params = {name: cp.Parameter(nonneg=True, name=name)
                        for name in ('d', 'a', 'b', 'beta2', 'delta1', 'delta2', 'n1', 'n2', 'eps')}
        coeffs = _Coeffs(**self._params)
        lam, U = np.linalg.eigh(self.D)
        if structure == 'reduced':
            # Distinct eigenvalues (relative tolerance 1e-9) and the coordinate -> block map.
            order = np.argsort(lam)
            groups: list[float] = []
            block_of = np.empty(self.m, dtype=int)
            for idx in order:
                if groups and abs(lam[idx] - groups[-1]) <= 1e-9 * max(1.0, abs(lam[idx])):
                    block_of[idx] = len(groups) - 1
                else:
                    groups.append(float(lam[idx]))
                    block_of[idx] = len(groups) - 1
            self._U = U
            self._block_of = block_of
            self._block_D = [np.array([[g]]) for g in groups]
        else:
            self._U = np.eye(self.m)
            self._block_of = np.zeros(self.m, dtype=int)
            self._block_D = [self.D]
        self._gamma = cp.Variable(name='gamma')
        self._t = cp.Variable(name='t') if margin else None
        self._blocks: list[dict[str, Any]] = []
        constraints: list[Any] = [self._gamma >= coeffs.eps]
        for Db in self._block_D:
            v = make_variables(Db.shape[0])
            v['gamma'] = self._gamma
            self._blocks.append(v)
            constraints += self._constraints(v, Db, coeffs)
        objective: cp.Maximize | cp.Minimize
        if margin:
            constraints.append(self._gamma <= self.bound)
            objective = cp.Maximize(self._t)
        else:
            objective = cp.Minimize(0)
        self.problem = cp.Problem(objective, constraints)
        if not self.problem.is_dcp(dpp=True):  # type: ignore[call-arg]  # pragma: no cover
            raise LmiError('internal: the LMI problem is not DPP')

    @property
    def n_blocks(self) -> int:
        """Number of independent blocks solved (distinct eigenvalues of D, or 1 if full)."""
        return len(self._block_D)

    def _constraints(self, v: Mapping[str, Any], Db: FloatArray, c: _Coeffs) -> list[Any]:
        k = 2 * Db.shape[0]
        mats = _lmi_matrices(v, Db, c, backend='cvxpy')
        cons: list[Any] = []
        t = self._t
        for name in LMI_NAMES[:4]:
            S = _sym(mats[name])
            eye = np.eye(S.shape[0])
            cons.append(S << (-t * eye if t is not None else -c.eps * eye))
        E = _sym(mats['lmi13'])
        eye3 = np.eye(3 * k)
        cons.append(E >> (t * eye3 if t is not None else c.eps * eye3))
        for name in SYM_NAMES:
            cons.append(v[name] >> c.eps * np.eye(k))
        if t is not None:
            R = self.bound
            for name in ('Z', 'W'):
                cons.append(v[name] << R * np.eye(k))
            cons.append(E << R * eye3)
            for name in ('X', 'X1'):
                Xv = v[name]
                r, s = Xv.shape
                cons.append(_sym(cp.bmat([[R * np.eye(r), Xv], [Xv.T, R * np.eye(s)]])) >> 0)
        return cons

    def _set(self, d: float, design: Design) -> None:
        for name, value in _coeff_values(d, design).items():
            self._params[name].value = value

    def _run(self, warm_start: bool) -> tuple[str, float, float | None]:
        t0 = time.perf_counter()
        try:
            with warnings.catch_warnings():
                # "Solution may be inaccurate": the status says so and is recorded; the numpy
                # certificate decides anyway.
                warnings.simplefilter('ignore', UserWarning)
                self.problem.solve(solver=self.solver, warm_start=warm_start,
                                   **self.solver_options)
            status = str(self.problem.status)
        except cp.error.SolverError:
            status = 'solver_error'
        seconds = time.perf_counter() - t0
        stats = self.problem.solver_stats
        solver_seconds = None
        if stats is not None and stats.solve_time is not None:
            solver_seconds = float(stats.solve_time)
        return status, seconds, solver_seconds

    def _full_values(self) -> dict[str, Any] | None:
        """Embed the block solution into full-size variables in the original coordinates."""
        if self._gamma.value is None or any(v['Z'].value is None for v in self._blocks):
            return None
        m, k = self.m, 2 * self.m
        if self.structure == 'full':
            vals: dict[str, Any] = {n: np.array(self._blocks[0][n].value, dtype=np.float64)
                                    for n in SYM_NAMES + FREE_SQUARE_NAMES + ('X',)}
            vals['gamma'] = float(self._gamma.value)
            return vals
        tilde = {n: np.zeros((k, k)) for n in SYM_NAMES + FREE_SQUARE_NAMES}
        tilde['X'] = np.zeros((m, k))
        for j in range(m):
            blk = self._blocks[self._block_of[j]]
            idx = np.array([j, m + j])
            for n in SYM_NAMES + FREE_SQUARE_NAMES:
                tilde[n][np.ix_(idx, idx)] = blk[n].value
            tilde['X'][j, idx] = np.asarray(blk['X'].value).reshape(2)
        U = self._U
        T = np.zeros((k, k))
        T[:m, :m] = U
        T[m:, m:] = U
        vals = {n: T @ tilde[n] @ T.T for n in SYM_NAMES + FREE_SQUARE_NAMES}
        for n in SYM_NAMES:
            vals[n] = 0.5 * (vals[n] + vals[n].T)
        vals['X'] = U @ tilde['X'] @ T.T
        vals['gamma'] = float(self._gamma.value)
        return vals

    def solve(self, d: float, *, beta1: float = PAPER_BETA1, beta2: float = PAPER_BETA2,
              delta1: float = PAPER_DELTA1, delta2: float = PAPER_DELTA2, h: float = PAPER_H,
              eps: float = DEFAULT_EPS, warm_start: bool = False) -> LmiResult:
        """Solve the feasibility problem (9)-(13) at delay d (s) and the given design."""
        if self.margin:
            raise LmiError('this LmiProblem was built for the maximum-margin problem')
        d = _check_delay(d)
        design = _design(beta1, beta2, delta1, delta2, h, eps)
        self._set(d, design)
        status, seconds, solver_seconds = self._run(warm_start)
        values = self._full_values() if status in _OK_STATUSES else None
        cert: dict[str, float] = {}
        K = Z = None
        feasible = False
        if values is not None:
            cert = certificate(values, self.D, d, beta1=beta1, beta2=beta2, delta1=delta1,
                               delta2=delta2, h=h)
            feasible = all(val < 0.0 for val in cert.values())
            Z = values['Z']
            K = values['X'] @ np.linalg.inv(Z)
        return LmiResult(d=d, status=status, feasible=feasible, K=K, Z=Z, values=values,
                         certificate=cert, solver=self.solver, structure=self.structure,
                         design=design, solve_seconds=seconds, solver_seconds=solver_seconds,
                         D=self.D)

    def solve_margin(self, d: float, *, beta1: float = PAPER_BETA1, beta2: float = PAPER_BETA2,
                     delta1: float = PAPER_DELTA1, delta2: float = PAPER_DELTA2,
                     h: float = PAPER_H, eps: float = DEFAULT_EPS) -> MarginResult:
        """Solve the maximum-margin problem at delay d (see :func:`max_margin`)."""
        if not self.margin:
            raise LmiError('this LmiProblem was built for the feasibility problem')
        d = _check_delay(d)
        design = _design(beta1, beta2, delta1, delta2, h, eps)
        self._set(d, design)
        status, seconds, _ = self._run(False)
        t_val = None
        values = None
        cert: dict[str, float] = {}
        if status in _OK_STATUSES and self._t is not None and self._t.value is not None:
            t_val = float(self._t.value)
            values = self._full_values()
            if values is not None:
                cert = certificate(values, self.D, d, beta1=beta1, beta2=beta2, delta1=delta1,
                                   delta2=delta2, h=h)
        return MarginResult(d=d, t=t_val, status=status, bound=self.bound, values=values,
                            certificate=cert, solve_seconds=seconds)


def synthesize(d: float, D: ModelSpec = 'planar', *, beta1: float = PAPER_BETA1,
               beta2: float = PAPER_BETA2, delta1: float = PAPER_DELTA1,
               delta2: float = PAPER_DELTA2, h: float = PAPER_H, eps: float = DEFAULT_EPS,
               solver: str = 'CLARABEL', structure: Structure = 'reduced',
               solver_options: Mapping[str, Any] | None = None) -> LmiResult:
    """Solve Theorem 1's LMIs (9)-(13) at delay d and return K = X Z^-1 with its certificate.

    Args:
        d: measurement delay, s (> 0).
        D: generalised inertia (m x m, SPD) or ``'planar'`` (m = 6) / ``'3d'`` (m = 12) for the
            Sec. VI arm.
        beta1, beta2, delta1, delta2, h: Theorem 1's scalars (defaults: the paper's).
        eps: strictness margin of every inequality.
        solver: ``'CLARABEL'`` or ``'SCS'``.
        structure: ``'reduced'`` (exact, fast) or ``'full'`` (dense, as printed).

    Returns:
        :class:`LmiResult`; check ``feasible`` (solver status AND numpy certificate) before using K.

    Raises:
        LmiError: bad D or solver not installed.  ValueError: bad design values.
    """
    prob = LmiProblem(D, structure=structure, solver=solver, solver_options=solver_options)
    return prob.solve(d, beta1=beta1, beta2=beta2, delta1=delta1, delta2=delta2, h=h, eps=eps)


def max_margin(d: float, D: ModelSpec = 'planar', *, beta1: float = PAPER_BETA1,
               beta2: float = PAPER_BETA2, delta1: float = PAPER_DELTA1,
               delta2: float = PAPER_DELTA2, h: float = PAPER_H, eps: float = DEFAULT_EPS,
               bound: float = 100.0, solver: str = 'CLARABEL',
               structure: Structure = 'reduced',
               solver_options: Mapping[str, Any] | None = None) -> MarginResult:
    """Maximise t subject to (9)-(12) <= -t I and E >= t I, with normalisation bounds.

    Positivity of Z, W, E11, E22, E33 (>= eps I) and gamma (>= eps) stays hard, so every point is
    a legitimate Theorem-1 candidate; Z, W, E <= bound I, gamma <= bound and ||X||, ||X1|| <= bound
    make the problem bounded.  t* > 0 (above eps) <=> the printed set is strictly feasible within
    the bounds; t* < 0 measures how far from feasible it is (the common eigenvalue violation).
    """
    prob = LmiProblem(D, structure=structure, solver=solver, solver_options=solver_options,
                      margin=True, bound=bound)
    return prob.solve_margin(d, beta1=beta1, beta2=beta2, delta1=delta1, delta2=delta2, h=h,
                             eps=eps)


@dataclass
class MaxDelayResult:
    """Bisection record of :func:`max_delay` (also unpacks as the 4-tuple of the brief)."""

    d_max: float | None
    solves: int
    seconds: float
    statuses: list[tuple[float, str, bool]]   # (d, solver status, certified feasible)
    best: LmiResult | None = None             # the certified solve at d_max

    def __iter__(self) -> Iterator[Any]:
        return iter((self.d_max, self.solves, self.seconds, self.statuses))


def max_delay(D: ModelSpec = 'planar', *, beta1: float = PAPER_BETA1, beta2: float = PAPER_BETA2,
              delta1: float = PAPER_DELTA1, delta2: float = PAPER_DELTA2, h: float = PAPER_H,
              eps: float = DEFAULT_EPS, tol: float = 1e-3, rtol: float = 1e-2,
              d_lo: float = 1e-4, d_hi: float | None = None, solver: str = 'CLARABEL',
              structure: Structure = 'reduced', solver_options: Mapping[str, Any] | None = None,
              problem: LmiProblem | None = None) -> MaxDelayResult:
    """Largest delay (s) for which (9)-(13) are certified feasible, by bisection.

    The bracket starts at [d_lo, d_hi]; d_hi defaults to the necessary bound (N1)
    (beta1-1)/beta2, which is infeasible by proof (if beta2 = 0: doubled from 1 s until a solve
    fails, at most 64 s).  A solve counts as feasible only when the numpy certificate confirms it;
    a solver failure counts as infeasible (conservative).  Feasibility is assumed monotone in d
    (the usual assumption; the statuses are returned to check).  If (N2) fails, returns None
    without solving.  Bisection stops when the bracket [lo, hi] is narrower than both ``tol``
    (s, absolute) and ``rtol * hi`` (so a d_max of a few ms is still found to 1 %); the returned
    d_max is the certified lower end lo.  An explicit ``d_hi`` that is itself feasible is
    returned as is (then d_max >= d_hi).  With ``problem`` an existing :class:`LmiProblem` is
    re-solved (D, structure, solver and solver_options are then taken from it).

    Returns:
        :class:`MaxDelayResult`; iterating it gives (d_max or None, solves, seconds, statuses).
    """
    t0 = time.perf_counter()
    if tol <= 0 or rtol <= 0:
        raise LmiArgumentError(f'tol and rtol must be > 0, got {tol}, {rtol}')
    _design(beta1, beta2, delta1, delta2, h, eps)  # validates
    kw = dict(beta1=beta1, beta2=beta2, delta1=delta1, delta2=delta2, h=h, eps=eps)
    statuses: list[tuple[float, str, bool]] = []
    if not necessary_conditions(d_lo, beta1=beta1, beta2=beta2, h=h)['n2']:
        return MaxDelayResult(None, 0, time.perf_counter() - t0, statuses)
    prob = problem or LmiProblem(D, structure=structure, solver=solver,
                                 solver_options=solver_options)
    warm = prob.solver == 'SCS'

    def feasible(d: float) -> LmiResult:
        res = prob.solve(d, warm_start=warm, **kw)
        statuses.append((d, res.status, res.feasible))
        return res

    d_bound = necessary_conditions(d_lo, beta1=beta1, beta2=beta2, h=h)['d_bound']
    if d_bound <= d_lo:
        return MaxDelayResult(None, 0, time.perf_counter() - t0, statuses)
    best = feasible(d_lo)
    if not best.feasible:
        return MaxDelayResult(None, len(statuses), time.perf_counter() - t0, statuses)
    lo = d_lo
    if d_hi is None:
        if math.isfinite(d_bound):
            hi = d_bound
        else:
            hi = 1.0
            while hi <= 64.0:
                res = feasible(hi)
                if not res.feasible:
                    break
                lo, best = hi, res
                hi *= 2.0
            else:
                return MaxDelayResult(lo, len(statuses), time.perf_counter() - t0, statuses, best)
    else:
        hi = min(float(d_hi), d_bound)
        if hi <= lo:
            raise LmiArgumentError(f'd_hi must be > d_lo, got {d_hi} <= {d_lo}')
        if hi < d_bound:
            res = feasible(hi)
            if res.feasible:
                return MaxDelayResult(hi, len(statuses), time.perf_counter() - t0, statuses, res)
    while hi - lo > min(tol, rtol * hi):
        # Geometric steps while the bracket spans more than a factor 4 (d_lo = 1e-4 s against
        # a (N1) bound of tens of seconds), arithmetic ones after.
        mid = math.sqrt(lo * hi) if hi > 4.0 * lo else 0.5 * (lo + hi)
        res = feasible(mid)
        if res.feasible:
            lo, best = mid, res
        else:
            hi = mid
    return MaxDelayResult(lo, len(statuses), time.perf_counter() - t0, statuses, best)


@dataclass
class FeasibilityMap:
    """d_max (s) over a beta2 x h grid; nan where (9)-(13) are infeasible even at d_lo."""

    beta2_values: FloatArray
    h_values: FloatArray
    d_max: FloatArray          # shape (len(beta2_values), len(h_values))
    solves: int
    seconds: float


def feasibility_map(beta2_values: Sequence[float], h_values: Sequence[float],
                    D: ModelSpec = 'planar', *, beta1: float = PAPER_BETA1,
                    delta1: float = PAPER_DELTA1, delta2: float = PAPER_DELTA2,
                    eps: float = DEFAULT_EPS, tol: float = 1e-3, rtol: float = 1e-2,
                    d_lo: float = 1e-4, solver: str = 'CLARABEL',
                    solver_options: Mapping[str, Any] | None = None) -> FeasibilityMap:
    """:func:`max_delay` over a grid of beta2 and h (one compiled problem for the whole grid)."""
    t0 = time.perf_counter()
    b2 = np.asarray(beta2_values, dtype=np.float64).reshape(-1)
    hv = np.asarray(h_values, dtype=np.float64).reshape(-1)
    prob = LmiProblem(D, solver=solver, solver_options=solver_options)
    out = np.full((b2.size, hv.size), np.nan)
    solves = 0
    for i, beta2 in enumerate(b2):
        for j, h in enumerate(hv):
            res = max_delay(D, beta1=beta1, beta2=float(beta2), delta1=delta1, delta2=delta2,
                            h=float(h), eps=eps, tol=tol, rtol=rtol, d_lo=d_lo, problem=prob)
            solves += res.solves
            if res.d_max is not None:
                out[i, j] = res.d_max
    return FeasibilityMap(b2, hv, out, solves, time.perf_counter() - t0)
