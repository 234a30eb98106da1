"""Exact stability analysis of linear retarded DDEs x' = A0 x + sum_k A_k x(t - tau_k).

Characteristic roots are the zeros of det Delta(s), Delta(s) = s I - A0 - sum_k A_k exp(-s tau_k).

Method:
  1. Spectral discretisation of the infinitesimal generator (Breda, Maset, Vermiglio, SIAM J.
     Sci. Comput. 27 (2005)): Chebyshev collocation of phi' on [-tau_max, 0] with N + 1 nodes, the
     boundary row being A0 phi(0) + sum_k A_k phi(-tau_k) (barycentric interpolation). Its
     rightmost eigenvalues converge spectrally to the rightmost characteristic roots. N is
     chosen from the root-modulus bound |s| <= ||A0|| + sum ||A_k|| exp(-alpha tau_k), valid for
     every root with Re s >= alpha, so that the roots that matter are resolved.
  2. Newton refinement of each candidate on the bordered system
     [Delta(s) v = 0, c^H v = 1] (quadratic convergence at simple roots).

Stability in h (x' = A0 x + A1 x(t - h) + sum_j B_j x(t - h - d_j)): the spectral abscissa
alpha(h) = max Re s is continuous in h for retarded systems, with alpha(0+) the abscissa of the
delay-free system. :func:`stability_h_range` samples alpha(h) + sigma on a uniform grid and
locates every sign change by Brent's method to ``tol``. Resolution: a stable (or unstable)
window narrower than the grid step h_max / n_scan, or two crossings inside one step, can be
missed; every crossing that is reported is accurate to ``tol`` (plus the root accuracy, ~1e-10).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from delay_tools.dde.search import negative_intervals
from delay_tools.errors import DdeError

FloatArray = NDArray[np.float64]
ComplexArray = NDArray[np.complex128]
#: A delayed term (A_k, tau_k): matrix (n, n) and delay (s, >= 0).
DelayTerm = tuple[ArrayLike, float]
_Terms = list[tuple[FloatArray, float]]

N_MIN = 24
N_MAX = 400


def _system(A0: ArrayLike, delays: Sequence[DelayTerm]) -> tuple[FloatArray, _Terms]:
    a0 = np.asarray(A0, dtype=np.float64)
    if a0.ndim != 2 or a0.shape[0] != a0.shape[1] or not np.all(np.isfinite(a0)):
        raise DdeError(f'A0 must be a finite square matrix, got shape {a0.shape}')
    n = a0.shape[0]
    terms: _Terms = []
    for i, term in enumerate(delays):
        try:
            Ak, tau = term
        except (TypeError, ValueError):
            raise DdeError(f'delays[{i}] must be a pair (A_k, tau_k), got {term!r}') from None
        ak = np.asarray(Ak, dtype=np.float64)
        if ak.shape != (n, n) or not np.all(np.isfinite(ak)):
            raise DdeError(f'delays[{i}] matrix must be finite with shape {(n, n)}, got {ak.shape}')
        tau_f = float(tau)
        if not (np.isfinite(tau_f) and tau_f >= 0):
            raise DdeError(f'delays[{i}] delay must be finite and >= 0, got {tau!r}')
        if tau_f == 0.0:
            a0 = a0 + ak
        else:
            terms.append((ak, tau_f))
    return a0, terms


def characteristic_matrix(
    s: complex, A0: ArrayLike, delays: Sequence[DelayTerm]
) -> NDArray[np.complex128]:
    """Delta(s) = s I - A0 - sum_k A_k exp(-s tau_k), shape (n, n), complex."""
    a0, terms = _system(A0, delays)
    return _delta(complex(s), a0, terms)


def _delta(s: complex, a0: FloatArray, terms: _Terms) -> NDArray[np.complex128]:
    d = s * np.eye(a0.shape[0], dtype=np.complex128) - a0
    for ak, tau in terms:
        d = d - ak * np.exp(-s * tau)
    return d


def _ddelta(s: complex, n: int, terms: _Terms) -> NDArray[np.complex128]:
    d = np.eye(n, dtype=np.complex128)
    for ak, tau in terms:
        d = d + tau * ak * np.exp(-s * tau)
    return d


def _cheb(N: int) -> tuple[FloatArray, FloatArray]:
    """Chebyshev points x_j = cos(pi j / N) and differentiation matrix (Trefethen, cheb.m)."""
    x = np.cos(np.pi * np.arange(N + 1) / N)
    c = np.ones(N + 1)
    c[0] = c[-1] = 2.0
    c = c * (-1.0) ** np.arange(N + 1)
    dX = x[:, None] - x[None, :]
    D = np.outer(c, 1.0 / c) / (dX + np.eye(N + 1))
    D = D - np.diag(D.sum(axis=1))
    return x, D


def _lagrange_row(x: FloatArray, xi: float) -> FloatArray:
    """Values at xi of the Lagrange basis on Chebyshev points x (barycentric, 2nd kind)."""
    N = x.size - 1
    w = (-1.0) ** np.arange(N + 1)
    w[0] *= 0.5
    w[-1] *= 0.5
    diff = xi - x
    hit = np.flatnonzero(np.abs(diff) < 1e-14)
    if hit.size:
        row = np.zeros(N + 1)
        row[hit[0]] = 1.0
        return row
    t = w / diff
    return np.asarray(t / t.sum(), dtype=np.float64)


def collocation_matrix(A0: ArrayLike, delays: Sequence[DelayTerm], n_cheb: int) -> FloatArray:
    """The n (N+1) square discretised generator (N = n_cheb) whose eigenvalues approximate roots.

    Raises:
        DdeError: bad system, no positive delay, or n_cheb < 2.
    """
    a0, terms = _system(A0, delays)
    if not terms:
        raise DdeError('collocation needs at least one positive delay')
    if not isinstance(n_cheb, (int, np.integer)) or n_cheb < 2:
        raise DdeError(f'n_cheb must be an integer >= 2, got {n_cheb!r}')
    return _collocation(a0, terms, int(n_cheb))


def _collocation(a0: FloatArray, terms: _Terms, N: int) -> FloatArray:
    n = a0.shape[0]
    tau_max = max(tau for _, tau in terms)
    x, D = _cheb(N)
    D = D * (2.0 / tau_max)                 # theta = tau_max (x - 1) / 2
    big = np.kron(D, np.eye(n))
    first = np.zeros((n, n * (N + 1)))
    first[:, :n] += a0
    for ak, tau in terms:
        row = _lagrange_row(x, 1.0 - 2.0 * tau / tau_max)
        first += np.kron(row[None, :], ak)
    big[:n, :] = first
    return np.asarray(big, dtype=np.float64)


def _n_for(a0: FloatArray, terms: _Terms, re_min: float) -> int:
    """Collocation degree resolving every root with Re s >= re_min.

    Such roots satisfy |s| <= rho = ||A0|| + sum ||A_k|| exp(max(0, -re_min) tau_k); their
    eigenfunctions exp(s theta) on [-tau_max, 0] have Chebyshev coefficients that decay fast
    once N > |s| tau_max / 2, so N = rho tau_max + 24 (clipped to [24, 400]) leaves a wide margin.
    """
    tau_max = max(tau for _, tau in terms)
    rho = np.linalg.norm(a0, 2) + sum(np.linalg.norm(ak, 2) * np.exp(max(0.0, -re_min) * tau)
                                       for ak, tau in terms)
    return int(min(N_MAX, max(N_MIN, np.ceil(rho * tau_max) + N_MIN)))


def _newton(s0: complex, a0: FloatArray, terms: _Terms,
            tol: float, max_iter: int) -> tuple[complex, bool]:
    with np.errstate(over='ignore', invalid='ignore'):
        return _newton_iter(complex(s0), a0, terms, tol, max_iter)


def _is_root(s: complex, a0: FloatArray, terms: _Terms) -> bool:
    d = _delta(s, a0, terms)
    if not np.all(np.isfinite(d)):
        return False
    sv = np.linalg.svd(d, compute_uv=False)
    return bool(sv[-1] <= 1e-9 * max(1.0, float(sv[0])))


def _newton_iter(s0: complex, a0: FloatArray, terms: _Terms, tol: float,
                 max_iter: int) -> tuple[complex, bool]:
    n = a0.shape[0]
    s = s0
    d = _delta(s, a0, terms)
    if not np.all(np.isfinite(d)):
        return s0, False
    _, _, vh = np.linalg.svd(d)
    v = vh[-1].conj()
    c = v.copy()
    for _ in range(max_iter):
        d = _delta(s, a0, terms)
        jac = np.zeros((n + 1, n + 1), dtype=np.complex128)
        jac[:n, :n] = d
        jac[:n, n] = _ddelta(s, n, terms) @ v
        jac[n, :n] = c.conj()
        if not np.all(np.isfinite(jac)):
            return s0, False
        rhs = -np.concatenate((d @ v, [c.conj() @ v - 1.0]))
        try:
            step = np.linalg.solve(jac, rhs)
        except np.linalg.LinAlgError:
            break
        if not np.all(np.isfinite(step)):
            return s0, False
        v = v + step[:n]
        s = s + complex(step[n])
        if abs(step[n]) <= tol * (1.0 + abs(s)):
            break
    return (s, True) if _is_root(s, a0, terms) else (s0, False)


def refine_root(s0: complex, A0: ArrayLike, delays: Sequence[DelayTerm], *, tol: float = 1e-13,
                max_iter: int = 30) -> tuple[complex, bool]:
    """Newton refinement of a characteristic root near ``s0`` (1/s): the package's one.

    Newton's method on the bordered system [Delta(s) v = 0, c^H v = 1] (c, v start as the
    smallest right singular vector of Delta(s0)); stops when the step in s is below
    ``tol`` (1 + |s|) or after ``max_iter`` iterations.

    Returns:
        (root, True) when the smallest singular value of Delta(root) is ~0 (relative 1e-9),
        else (s0, False).

    Raises:
        DdeError: bad system.
    """
    a0, terms = _system(A0, delays)
    return _newton(complex(s0), a0, terms, float(tol), int(max_iter))


def _dedupe(roots: list[complex], tol: float) -> list[complex]:
    out: list[complex] = []
    for z in roots:
        if all(abs(z - w) > tol * (1.0 + abs(z)) for w in out):
            out.append(z)
    return out


def _eig(mat: FloatArray) -> ComplexArray:
    return np.asarray(np.linalg.eigvals(mat), dtype=np.complex128)


def _refined(lam: ComplexArray, a0: FloatArray, terms: _Terms, N: int,
             n_cand: int, tol: float, max_iter: int) -> list[complex]:
    """Newton-refine the rightmost *resolved* collocation eigenvalues.

    Eigenvalues with |lambda| tau_max > N are not resolved by degree N (the largest ones are
    discretisation artefacts of the differentiation matrix, often right of true roots) and are
    not used as starting points.
    """
    tau_max = max(tau for _, tau in terms)
    resolved = lam[np.abs(lam) * tau_max <= N]
    if resolved.size == 0:
        resolved = lam
    order = np.argsort(-resolved.real)
    found: list[complex] = []
    for z in resolved[order[:n_cand]]:
        s, ok = _newton(complex(z), a0, terms, tol, max_iter)
        if ok:
            found.append(s)
    return _dedupe(found, 1e-8)


def rightmost_roots(
    A0: ArrayLike, delays: Sequence[DelayTerm], *, n_roots: int = 4, re_min: float | None = None,
    n_cheb: int | None = None, newton_tol: float = 1e-13, max_iter: int = 30,
) -> ComplexArray:
    """The ``n_roots`` rightmost characteristic roots, sorted by decreasing real part (1/s).

    Args:
        A0: (n, n) matrix of the undelayed term.
        delays: pairs (A_k (n, n), tau_k >= 0 s); zero delays are added to A0.
        n_roots: how many roots to return (>= 1; conjugate pairs count as two).
        re_min: resolve every root with Re s >= re_min (sets the collocation degree from the
            root-modulus bound). Default: repeated passes, each resolving every root right of
            the n_roots-th rightmost root found by the previous one (doubling N while fewer
            than n_roots roots are found), until N stops growing (at most N = 400).
        n_cheb: fixed Chebyshev degree N instead (overrides re_min).
        newton_tol: relative step tolerance of the Newton refinement.
        max_iter: Newton iterations per root.

    Returns:
        Complex array of shape (k,), k <= n_roots: Newton-refined roots only (candidates whose
        refinement fails are dropped), each with smallest singular value of Delta(s) ~ 0.

    Raises:
        DdeError: bad arguments, or no candidate could be refined.
    """
    if not isinstance(n_roots, (int, np.integer)) or n_roots < 1:
        raise DdeError(f'n_roots must be an integer >= 1, got {n_roots!r}')
    a0, terms = _system(A0, delays)
    if not terms:
        eig = np.linalg.eigvals(a0).astype(np.complex128)
        return eig[np.lexsort((-eig.imag, -eig.real))][:n_roots]
    n_cand = 2 * int(n_roots) + 2
    if n_cheb is not None:
        if not isinstance(n_cheb, (int, np.integer)) or n_cheb < 2:
            raise DdeError(f'n_cheb must be an integer >= 2, got {n_cheb!r}')
        N = int(n_cheb)
    elif re_min is not None:
        if not np.isfinite(re_min):
            raise DdeError(f're_min must be finite, got {re_min!r}')
        N = _n_for(a0, terms, float(re_min))
    else:
        # Pass 1 resolves the roots with Re s >= 0; each further pass resolves every root right
        # of the n_roots-th rightmost root found so far, until N stops growing.
        N = _n_for(a0, terms, 0.0)
        while True:
            found = _refined(_eig(_collocation(a0, terms, N)), a0, terms, N, n_cand,
                             newton_tol, max_iter)
            reals = sorted((z.real for z in found), reverse=True)
            edge = reals[min(len(reals), int(n_roots)) - 1] if reals else -np.inf
            N_next = _n_for(a0, terms, edge) if np.isfinite(edge) else N_MAX
            if len(found) < n_roots:                 # too few refined: resolve further left
                N_next = max(N_next, 2 * N)
            N_next = min(N_next, N_MAX)
            if N_next <= N:
                if not found:
                    raise DdeError(f'no characteristic root could be refined (N = {N})')
                return _sorted(found, n_roots)
            N = N_next
    roots = _refined(_eig(_collocation(a0, terms, N)), a0, terms, N, n_cand,
                     newton_tol, max_iter)
    if not roots:
        raise DdeError(f'no characteristic root could be refined (N = {N})')
    return _sorted(roots, n_roots)


def _sorted(roots: list[complex], n_roots: int) -> ComplexArray:
    arr = np.array(roots, dtype=np.complex128)
    arr = arr[np.lexsort((-arr.imag, -arr.real))]
    return arr[:n_roots]


def spectral_abscissa(
    A0: ArrayLike, delays: Sequence[DelayTerm], *, re_min: float | None = None,
    n_cheb: int | None = None,
) -> float:
    """max Re of the characteristic roots (1/s); the DDE is exponentially stable iff < 0.

    With ``re_min`` only roots with Re s >= re_min are guaranteed resolved: a result below
    re_min means "every root is left of re_min" (its value is then a true root but maybe not
    the rightmost one).
    """
    return float(rightmost_roots(A0, delays, n_roots=1, re_min=re_min, n_cheb=n_cheb)[0].real)


def _delays_at(h: float, A1: FloatArray, extra: Sequence[tuple[ArrayLike, float]]) -> list[DelayTerm]:
    terms: list[DelayTerm] = [(A1, h)]
    terms.extend((B, h + float(d)) for B, d in extra)
    return terms


@dataclass(frozen=True)
class HRange:
    """Result of :func:`stability_h_range`."""

    intervals: tuple[tuple[float, float], ...]  #: h-intervals (s) where alpha(h) < -sigma
    sigma: float                                #: required decay rate, 1/s
    h_max: float                                #: end of the scanned range, s
    step: float                                 #: scan resolution h_max / n_scan, s
    grid: FloatArray                            #: scanned h values, s
    abscissa: FloatArray                        #: alpha(h) on the grid, 1/s

    @property
    def delay_margin(self) -> float:
        """End of the interval that starts at h = 0 (0.0 if the delay-free system fails)."""
        if self.intervals and self.intervals[0][0] == 0.0:
            return self.intervals[0][1]
        return 0.0


def stability_h_range(
    A0: ArrayLike, A1: ArrayLike, *, h_max: float, extra: Sequence[tuple[ArrayLike, float]] = (),
    sigma: float = 0.0, n_scan: int = 200, tol: float = 1e-9, n_cheb: int | None = None,
    guard: float = 0.1,
) -> HRange:
    """Delays h in [0, h_max] for which x' = A0 x + A1 x(t-h) + sum B_j x(t-h-d_j) decays at >= sigma.

    "Decays at >= sigma" means every characteristic root has Re s < -sigma (sigma = 0: exponential
    stability). The scan evaluates alpha(h) at h = 0 (delay-free limit, with the extra terms still
    delayed by d_j) and at n_scan equal steps up to h_max; each sign change of alpha + sigma is
    refined by Brent's method to ``tol`` (s). An interval that reaches h_max is reported as ending
    at h_max (it may continue beyond).

    Args:
        A0, A1: (n, n) matrices; extra: pairs (B_j, d_j >= 0 s) for terms delayed by h + d_j.
        h_max: end of the scan, s (> 0); sigma: required decay rate, 1/s (>= 0).
        n_scan: number of scan steps (>= 2); tol: crossing tolerance, s.
        n_cheb: collocation degree (default: resolve every root with Re s >= -sigma - guard).
        guard: see n_cheb, 1/s (> 0). The sign of alpha(h) + sigma is exact whenever the roots
            right of -sigma - guard are resolved; ``abscissa`` values below that are a true
            root's real part but not necessarily the rightmost one.

    Raises:
        DdeError: bad arguments.
    """
    a0 = np.asarray(A0, dtype=np.float64)
    a1 = np.asarray(A1, dtype=np.float64)
    if not (np.isfinite(h_max) and h_max > 0):
        raise DdeError(f'h_max must be > 0, got {h_max!r}')
    if not (np.isfinite(sigma) and sigma >= 0):
        raise DdeError(f'sigma must be >= 0, got {sigma!r}')
    if not isinstance(n_scan, (int, np.integer)) or n_scan < 2:
        raise DdeError(f'n_scan must be an integer >= 2, got {n_scan!r}')
    if not (np.isfinite(tol) and tol > 0):
        raise DdeError(f'tol must be > 0, got {tol!r}')
    if not (np.isfinite(guard) and guard > 0):
        raise DdeError(f'guard must be > 0, got {guard!r}')
    _system(a0, _delays_at(1.0, a1, extra))          # validate shapes once

    re_min = -float(sigma) - float(guard)

    def g(h: float) -> float:
        terms = _delays_at(h, a1, extra)
        try:
            alpha = spectral_abscissa(a0, terms, re_min=re_min, n_cheb=n_cheb)
        except DdeError:        # nothing refined at that resolution: use the automatic one
            alpha = spectral_abscissa(a0, terms)
        return alpha + sigma

    grid = np.linspace(0.0, float(h_max), int(n_scan) + 1)
    vals = np.array([g(float(h)) for h in grid])
    intervals = negative_intervals(g, grid, vals, xtol=tol)
    return HRange(tuple(intervals), float(sigma), float(h_max), float(h_max) / int(n_scan),
                  grid, vals - sigma)


def delay_margin(
    A0: ArrayLike, A1: ArrayLike, *, h_max: float, sigma: float = 0.0,
    extra: Sequence[tuple[ArrayLike, float]] = (), n_scan: int = 200, tol: float = 1e-9,
) -> float:
    """Largest h (s) such that the decay rate is >= sigma for every delay in [0, h].

    The end of the first interval of :func:`stability_h_range` (h_max if it reaches h_max,
    0.0 if the delay-free system already fails).
    """
    return stability_h_range(A0, A1, h_max=h_max, sigma=sigma, extra=extra, n_scan=n_scan,
                             tol=tol).delay_margin
