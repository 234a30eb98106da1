"""The arm's tracking-error dynamics linearised along a reference (A0(t) along q_r).

For the law ``joint_feedforward`` (law (7)-(8) in joint coordinates, see
delay_controller.laws.joint_feedforward)::

    tau(t) = M(q_r) (qdd_r + K e(t - d)) + C(q_r, qd_r) qd_r + g(q_r),   e = x - x_r,

the plant M(q) qdd + C(q, qd) qd + g(q) = tau linearised about x_r(t) = [q_r(t); qd_r(t)] gives
exactly (first order in e, M(q)^-1 M(q_r) = I at the reference)::

    e'(t) = A0(t) e(t) + B K e(t - d),   B = [0; I] (shape (2n, n)),
    A0(t) = d f / d x (x_r(t), tau_ff(t)),   tau_ff = inverse dynamics at the reference.

A0(t) is the double integrator [[0, I], [0, 0]] plus the undelayed "stiffness and damping" of
gravity, inertia and Coriolis terms around the moving reference (for the Sec. VI arm and
q_r = [sin t, cos 2t] its open-loop eigenvalues reach Re 2.58 1/s): terms the paper folds into
its w(t) and dB, and which a delayed feedback cannot cancel.  The derivative is a central
finite difference of ``delay_plant.arm2dof.state_derivative`` (step ``fd_step``; error
O(fd_step^2), about 1e-10 here).

:func:`frozen_abscissa` is the worst spectral abscissa of the frozen-time systems
(A0(t_i), B K, d) over the sample times (``delay_tools.dde.roots``); < 0 at every t_i is
necessary for a K to work along the whole reference and (for a slowly varying A0) a heuristic
for sufficiency - not a proof for the time-varying system; the LMI of
:mod:`delay_tools.lmi.jensen` is.
:func:`delay_tools.design.spectral.spectral_design` minimises it over diagonal PD gains.
"""

from __future__ import annotations

import math
from typing import Callable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from delay_controller.references import ReferenceSample
from delay_plant import arm2dof
from delay_tools.dde import roots as dde_roots
from delay_tools.errors import DesignError

FloatArray = NDArray[np.float64]
ReferenceFn = Callable[[float], ReferenceSample]

#: Samples per period of the Sec. VI reference (2 pi s) used by default.
DEFAULT_SAMPLES = 24
#: Period of q_r = [sin t, cos 2t], s.
BAHRAMI_PERIOD = 2.0 * math.pi
#: A design made on N samples per period is rechecked on DENSE_FACTOR x N (between samples
#: A0(t) may leave the sampled polytope).
DENSE_FACTOR = 4


def input_matrix(n: int = 2) -> FloatArray:
    """B = [0; I], shape (2n, n): the feedback enters as a joint acceleration."""
    return np.vstack((np.zeros((n, n)), np.eye(n)))


def double_integrator(n: int = 2) -> FloatArray:
    """A = [[0, I], [0, 0]], shape (2n, 2n): the error dynamics with every A0(t) term dropped."""
    return np.block([[np.zeros((n, n)), np.eye(n)], [np.zeros((n, n)), np.zeros((n, n))]])


def sample_times(count: int = DEFAULT_SAMPLES, period: float = BAHRAMI_PERIOD) -> FloatArray:
    """``count`` equally spaced times in [0, period), s."""
    if count < 1:
        raise DesignError(f'count must be >= 1, got {count}')
    if not (math.isfinite(period) and period > 0):
        raise DesignError(f'period must be finite and > 0, got {period}')
    return np.linspace(0.0, period, int(count), endpoint=False)


def error_dynamics_matrix(params: arm2dof.Arm2DofParams, reference: ReferenceFn, t: float, *,
                          fd_step: float = 1e-6) -> FloatArray:
    """A0(t) (module docstring), shape (4, 4), 1/s and 1/s^2 entries."""
    ref = reference(float(t))
    x_r = np.concatenate((ref.position, ref.velocity))
    tau = arm2dof.inverse_dynamics(params, ref.position, ref.velocity, ref.acceleration)
    A0 = np.zeros((4, 4))
    for j in range(4):
        dx = np.zeros(4)
        dx[j] = fd_step
        A0[:, j] = (arm2dof.state_derivative(params, x_r + dx, tau)
                    - arm2dof.state_derivative(params, x_r - dx, tau)) / (2.0 * fd_step)
    return A0


def error_dynamics_matrices(params: arm2dof.Arm2DofParams, reference: ReferenceFn,
                            times: ArrayLike) -> FloatArray:
    """A0(t_i) for every t_i in ``times`` (s), shape (len(times), 4, 4)."""
    ts = np.atleast_1d(np.asarray(times, dtype=np.float64))
    if ts.ndim != 1 or ts.size == 0 or not np.all(np.isfinite(ts)):
        raise DesignError('times must be a non-empty 1-D array of finite numbers')
    return np.stack([error_dynamics_matrix(params, reference, float(t)) for t in ts])


def stack_vertices(A0s: ArrayLike) -> FloatArray:
    """``A0s`` as a checked stack of shape (N, 2n, 2n), N >= 1 (one (2n, 2n) matrix is N = 1)."""
    arr = np.asarray(A0s, dtype=np.float64)
    if arr.ndim == 2:
        arr = arr[None]
    if arr.ndim != 3 or arr.shape[0] == 0 or arr.shape[1] != arr.shape[2] or arr.shape[1] % 2:
        raise DesignError(f'A0s must have shape (N, 2n, 2n) with N >= 1, got {arr.shape}')
    if not np.all(np.isfinite(arr)):
        raise DesignError('A0s must be finite')
    return arr


def open_loop_growth(A0s: ArrayLike) -> float:
    """max over i of the largest real part of eig(A0(t_i)), 1/s (> 0: unstable without feedback)."""
    return float(max(np.linalg.eigvals(A).real.max() for A in stack_vertices(A0s)))


def pd_gain(kp: ArrayLike, kd: ArrayLike) -> FloatArray:
    """K = [-diag(kp), -diag(kd)], shape (n, 2n), from positive per-joint gains."""
    kp_arr = np.atleast_1d(np.asarray(kp, dtype=np.float64))
    kd_arr = np.atleast_1d(np.asarray(kd, dtype=np.float64))
    if kp_arr.shape != kd_arr.shape or kp_arr.ndim != 1:
        raise DesignError(f'kp and kd must be vectors of one length, got {kp_arr.shape}, '
                         f'{kd_arr.shape}')
    if np.any(~(kp_arr > 0)) or np.any(~(kd_arr > 0)) or not np.all(np.isfinite(kp_arr + kd_arr)):
        raise DesignError(f'kp and kd must be finite and > 0, got {kp_arr.tolist()}, '
                         f'{kd_arr.tolist()}')
    return -np.hstack((np.diag(kp_arr), np.diag(kd_arr)))


def frozen_abscissa(A0s: ArrayLike, K: ArrayLike, d: float) -> float:
    """max_i of the spectral abscissa (1/s) of e' = A0(t_i) e + B K e(t - d)."""
    if not (math.isfinite(d) and d >= 0):
        raise DesignError(f'd must be finite and >= 0, got {d}')
    K_arr = np.asarray(K, dtype=np.float64)
    A0_arr = stack_vertices(A0s)
    n = A0_arr.shape[-1] // 2
    if K_arr.shape != (n, 2 * n):
        raise DesignError(f'K must have shape ({n}, {2 * n}), got {K_arr.shape}')
    BK = input_matrix(n) @ K_arr
    worst = -math.inf
    for A0 in A0_arr:
        if d == 0:
            alpha = float(np.linalg.eigvals(A0 + BK).real.max())
        else:
            alpha = dde_roots.spectral_abscissa(A0, [(BK, d)])
        worst = max(worst, alpha)
    return worst


def bahrami_vertices(samples: int, *, params: arm2dof.Arm2DofParams | None = None,
                     reference: ReferenceFn | None = None) -> FloatArray:
    """A0(t_i) of the Sec. VI arm along q_r = [sin t, cos 2t] at ``samples`` times per period.

    Returns:
        shape (samples, 4, 4), 1/s and 1/s^2 entries (:func:`error_dynamics_matrices`).
    """
    from delay_controller.references import bahrami_reference
    return error_dynamics_matrices(params or arm2dof.Arm2DofParams(),
                                   reference or bahrami_reference, sample_times(samples))
