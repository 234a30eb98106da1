"""Imaginary-axis crossings and decay-rate h ranges of a sampled PD-like joint loop with two delays.

The loop (one joint of Gomez's example, beyond the paper's LMI)::

    x = [e, de/dt];  x'(t) = A x(t) + B k1 C x(t - d) + B k2 C x(t - h - d),
    A = [[0, 1], [a1, a2]],  B = [0, b1]^T,  C = [1, 0]

(d = 0 is eq. (5) of the paper). :func:`crossing_analysis` gives the exact stable h ranges from
the crossing frequencies (Cooke and van den Driessche), :func:`decay_h_intervals` the h ranges
with decay rate >= sigma from a scan of the spectral abscissa (:mod:`delay_tools.dde.roots`).
Both locate sign changes with :mod:`delay_tools.dde.search`.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from delay_tools.dde import roots as dde_roots
from delay_tools.dde.search import negative_intervals, sign_changes
from delay_tools.errors import DdeError

__all__ = ['crossing_analysis', 'decay_h_intervals', 'joint_loop_terms']

FloatArray = NDArray[np.float64]


def joint_loop_terms(a1: float, a2: float, b1: float, k1: float, k2: float, h: float, d: float
                     ) -> tuple[FloatArray, list[dde_roots.DelayTerm]]:
    """(A, [(B k1 C, d), (B k2 C, h + d)]) of the loop above, for :mod:`delay_tools.dde.roots`.

    a1 (1/s^2), a2 (1/s), b1 (plant gain), k1, k2 (gains), h, d (s); matrices (2, 2).
    """
    A = np.array([[0.0, 1.0], [a1, a2]])
    T1 = np.array([[0.0, 0.0], [b1 * k1, 0.0]])
    T2 = np.array([[0.0, 0.0], [b1 * k2, 0.0]])
    return A, [(T1, float(d)), (T2, float(h) + float(d))]


def crossing_analysis(a1: float, a2: float, b1: float, *, k1: float, k2: float, d: float = 0.0,
                      h_cap: float = 6.0, n_grid: int = 20000) -> dict[str, Any]:
    """Exact imaginary-axis crossings in h of the loop above.

    Characteristic function p(s) + q(s) exp(-s h) with p(s) = s^2 - a2 s - a1 - b1 k1 e^{-s d},
    q(s) = -b1 k2 e^{-s d}. A root s = j w (w > 0) exists for some h iff |p(j w)| = |b1 k2|;
    such w lie in (0, W], W the positive root of W^2 - |a2| W - |a1| - |b1| (|k1| + |k2|) = 0.
    They are found as sign changes of |p(j w)|^2 - (b1 k2)^2 on ``n_grid`` points of (0, 1.05 W]
    refined by Brent's method (a tangential, double crossing frequency can be missed). Each w
    gives the crossing delays h_k = h_0 + 2 pi k / w >= 0 with exp(-j w h_0) = -p(j w)/q(j w),
    and the direction sign Re ds/dh there (+1: a root pair moves right). Counting unstable
    roots from h = 0 (new roots of a retarded equation come from Re s = -inf) gives the exact
    stable intervals in [0, h_cap] (s).

    Returns:
        dict: ``crossing_frequencies`` (rad/s), ``crossing_delays`` (s, sorted, <= h_cap),
        ``directions`` (+1/-1 per delay), ``unstable_at_h0`` (number of roots with Re s > 0 at
        h = 0), ``root_at_zero`` (s = 0 is a root for every h), ``stable_intervals`` (list of
        [start, end] s; an end equal to h_cap means "at least up to h_cap"), ``h_stable_max``
        (end of the interval starting at 0; None when the loop is stable for every h >= 0; 0.0
        when it is not stable at h = 0), ``h_cap`` (s) and ``frequency_bound`` W (rad/s).
    """
    d = float(d)
    qabs = abs(b1 * k2)

    def p(s: complex | NDArray[np.complex128]) -> Any:
        return s * s - a2 * s - a1 - b1 * k1 * np.exp(-s * d)

    def f(w: float | FloatArray) -> Any:
        return np.abs(p(1j * np.asarray(w))) ** 2 - qabs ** 2

    c = abs(a1) + abs(b1) * (abs(k1) + abs(k2))
    W = 0.5 * (abs(a2) + math.sqrt(a2 * a2 + 4.0 * c))
    n = max(int(n_grid), int(40 * W * d) + 1)
    grid = np.linspace(W * 1e-9, 1.05 * W + 1e-9, n)
    freqs: list[float] = []
    if qabs > 0:                                     # k2 = 0: the loop does not depend on h
        freqs = [w for w, _ in sign_changes(lambda w: float(f(w)), grid, f(grid),
                                            xtol=1e-14, rtol=1e-14)]
    root_at_zero = abs(a1 + b1 * (k1 + k2)) <= 1e-12 * (1.0 + abs(a1) + abs(b1 * (k1 + k2)))
    A, terms0 = joint_loop_terms(a1, a2, b1, k1, k2, 0.0, d)
    roots0 = dde_roots.rightmost_roots(A, terms0, n_roots=8, re_min=0.0)
    unstable0 = int(np.sum(roots0.real > 0))
    if root_at_zero:
        unstable0 = max(unstable0, 1)
    events: list[tuple[float, int, float]] = []      # (h, direction, w)
    first: float | None = None                       # smallest crossing delay (any h)
    for w in freqs:
        s = 1j * w
        qv = -b1 * k2 * np.exp(-s * d)
        h0 = float(np.mod(-np.angle(-p(s) / qv), 2.0 * np.pi) / w)   # exp(-s h0) = -p/q
        first = h0 if first is None else min(first, h0)
        dp = 2.0 * s - a2 + b1 * k1 * d * np.exp(-s * d)
        dq = b1 * k2 * d * np.exp(-s * d)
        k = 0
        while h0 + 2.0 * np.pi * k / w <= h_cap:
            hk = h0 + 2.0 * np.pi * k / w
            e = np.exp(-s * hk)
            dsdh = s * qv * e / (dp + (dq - hk * qv) * e)
            events.append((hk, 1 if dsdh.real > 0 else -1, w))
            k += 1
    events.sort()
    intervals: list[list[float]] = []
    count = unstable0
    start: float | None = 0.0 if count == 0 else None
    for hk, direction, _ in events:
        count = max(count + 2 * direction, 0)
        if count > 0 and start is not None:
            if hk > start:
                intervals.append([start, hk])
            start = None
        elif count == 0 and start is None:
            start = hk
    if start is not None:
        intervals.append([start, float(h_cap)])
    h_stable_max = 0.0 if unstable0 > 0 else first
    return {'crossing_frequencies': freqs,
            'crossing_delays': [e[0] for e in events], 'directions': [e[1] for e in events],
            'unstable_at_h0': unstable0, 'root_at_zero': bool(root_at_zero),
            'stable_intervals': intervals, 'h_stable_max': h_stable_max,
            'h_cap': float(h_cap), 'frequency_bound': W}


def decay_h_intervals(a1: float, a2: float, b1: float, *, k1: float, k2: float, d: float,
                      sigma: float, h_scan: float = 6.0, n_scan: int = 60, tol: float = 1e-9,
                      guard: float = 0.1) -> dict[str, Any]:
    """Delays h in [0, h_scan] (s) with every root at Re s < -sigma (decay rate >= sigma, 1/s).

    Scan of alpha(h) + sigma (alpha = spectral abscissa, :mod:`delay_tools.dde.roots`) at
    n_scan + 1 equal steps, each sign change refined by Brent's method to ``tol`` (s); a window
    narrower than h_scan / n_scan can be missed (as in :func:`dde_roots.stability_h_range`,
    which this equals for d = 0). ``h_decay_sigma_max`` is the end of the interval that starts
    at h = 0 (0.0 if h = 0 already fails; h_scan if it reaches the end of the scan: a lower
    bound then).
    """
    re_min = -float(sigma) - float(guard)

    def g(h: float) -> float:
        A, terms = joint_loop_terms(a1, a2, b1, k1, k2, h, d)
        try:
            alpha = dde_roots.spectral_abscissa(A, terms, re_min=re_min)
        except DdeError:
            alpha = dde_roots.spectral_abscissa(A, terms)
        return alpha + sigma

    grid = np.linspace(0.0, float(h_scan), int(n_scan) + 1)
    vals = [g(float(h)) for h in grid]
    intervals = [list(iv) for iv in negative_intervals(g, grid, vals, xtol=tol)]
    first = intervals[0][1] if intervals and intervals[0][0] == 0.0 else 0.0
    return {'sigma': float(sigma), 'decay_intervals': intervals, 'h_decay_sigma_max': first,
            'reaches_scan_end': bool(intervals and intervals[-1][1] == float(h_scan)
                                     and first == float(h_scan)),
            'h_scan': float(h_scan), 'n_scan': int(n_scan), 'scan_step': float(h_scan) / n_scan}
