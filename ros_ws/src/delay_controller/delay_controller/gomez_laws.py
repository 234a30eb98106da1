"""Control laws of Gomez (delay-based (11)-(12) and PD (13)), a trapezoidal reference, a history.

Sign convention (paper, Sec. 3): the tracking error is e = q_d - q (rad). The applied armature
voltage is v = u_pr + u (11) with the model feedforward u_pr (see
``delay_plant.motor_joints.feedforward_voltage``) and

    delay-based (12):  u(t) = k1 e(t) + k2 e(t - h),
    PD (13):           u(t) = kp e(t) + kd e'(t),  e' by a backward difference here.

With the paper's b1 = -r K_m / J_m < 0 the closed loop e'' = a2 e' + b1 (k1 e + k2 e(t-h)) + ...
is damped by *positive* gains (k1, k2 > 0), as in the paper's tuning (3, 2) and (215, 53).

All functions work per joint and broadcast over joints: arrays of shape (n,) (or scalars).
"""

from __future__ import annotations

import bisect
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .errors import LawError

FloatArray = NDArray[np.float64]


def _finite(name: str, value: ArrayLike) -> FloatArray:
    arr = np.asarray(value, dtype=np.float64)
    if not np.all(np.isfinite(arr)):
        raise LawError(f'{name} must be finite, got {value!r}')
    return arr


def _same_shape(**arrays: FloatArray) -> tuple[int, ...]:
    try:
        return np.broadcast_shapes(*(a.shape for a in arrays.values()))
    except ValueError:
        shapes = {k: a.shape for k, a in arrays.items()}
        raise LawError(f'shapes do not broadcast: {shapes}') from None


def tracking_error(q_d: ArrayLike, q: ArrayLike) -> FloatArray:
    """e = q_d - q (rad), the paper's sign convention; shapes broadcast."""
    qd_arr = _finite('q_d', q_d)
    q_arr = _finite('q', q)
    _same_shape(q_d=qd_arr, q=q_arr)
    return np.asarray(qd_arr - q_arr, dtype=np.float64)


def delay_based_voltage(
    u_pr: ArrayLike, e_now: ArrayLike, e_delayed: ArrayLike, k1: ArrayLike, k2: ArrayLike
) -> FloatArray:
    """v = u_pr + k1 e(t) + k2 e(t - h), eqs. (11)-(12).

    Args:
        u_pr: model feedforward, shape (n,), V.
        e_now: e(t) = q_d(t) - q(t), shape (n,), rad.
        e_delayed: e(t - h), shape (n,), rad.
        k1, k2: gains per joint (scalar or shape (n,)), V/rad.

    Returns:
        The armature voltage v, shape (n,), V.

    Raises:
        LawError: a value is not finite or the shapes do not broadcast.
    """
    arrs = {'u_pr': _finite('u_pr', u_pr), 'e_now': _finite('e_now', e_now),
            'e_delayed': _finite('e_delayed', e_delayed), 'k1': _finite('k1', k1),
            'k2': _finite('k2', k2)}
    _same_shape(**arrs)
    return np.asarray(arrs['u_pr'] + arrs['k1'] * arrs['e_now'] + arrs['k2'] * arrs['e_delayed'],
                      dtype=np.float64)


def pd_voltage(
    u_pr: ArrayLike, e: ArrayLike, e_prev: ArrayLike, dt: float, kp: ArrayLike, kd: ArrayLike
) -> FloatArray:
    """v = u_pr + kp e + kd (e - e_prev) / dt, eq. (13) with a backward-difference e'.

    Args:
        u_pr: model feedforward, shape (n,), V.
        e: e at this sample, shape (n,), rad.
        e_prev: e at the previous sample, shape (n,), rad.
        dt: time between the two samples, s (> 0).
        kp: proportional gain (scalar or (n,)), V/rad.
        kd: derivative gain (scalar or (n,)), V s/rad.

    Returns:
        The armature voltage v, shape (n,), V.

    Raises:
        LawError: dt <= 0, a value not finite, or shapes that do not broadcast.
    """
    if not (np.isfinite(dt) and dt > 0):
        raise LawError(f'dt must be a finite number > 0, got {dt!r}')
    arrs = {'u_pr': _finite('u_pr', u_pr), 'e': _finite('e', e), 'e_prev': _finite('e_prev', e_prev),
            'kp': _finite('kp', kp), 'kd': _finite('kd', kd)}
    _same_shape(**arrs)
    de = (arrs['e'] - arrs['e_prev']) / float(dt)
    return np.asarray(arrs['u_pr'] + arrs['kp'] * arrs['e'] + arrs['kd'] * de, dtype=np.float64)


# ----------------------------------------------------------------------------------------------
# Trapezoidal-velocity reference.
# ----------------------------------------------------------------------------------------------

@dataclass(frozen=True, eq=False)
class TrapezoidalProfile:
    """Rest-to-rest trapezoidal-velocity reference per joint (each joint on its own timing).

    Joint i accelerates at a_max to the cruise speed v_max, cruises, and decelerates at a_max to
    rest at ``goal``; when |goal - start| < v_max^2 / a_max the cruise speed is not reached and the
    profile is triangular with peak speed sqrt(|goal - start| a_max). Before ``t_start`` the
    reference rests at ``start``; after the motion it rests at ``goal``. The acceleration is
    taken right-continuous at the switching instants.

    Args:
        start: initial positions, shape (n,), rad.
        goal: final positions, shape (n,), rad.
        v_max: speed limit (> 0), scalar or shape (n,), rad/s.
        a_max: acceleration limit (> 0), scalar or shape (n,), rad/s^2.
        t_start: start time of the motion, s.

    Raises:
        LawError: bad shapes, non-finite values, or non-positive limits.
    """

    start: ArrayLike
    goal: ArrayLike
    v_max: ArrayLike
    a_max: ArrayLike
    t_start: float = 0.0
    _q0: FloatArray = field(init=False, repr=False)
    _dist: FloatArray = field(init=False, repr=False)
    _sign: FloatArray = field(init=False, repr=False)
    _a: FloatArray = field(init=False, repr=False)
    _v_peak: FloatArray = field(init=False, repr=False)
    _t_acc: FloatArray = field(init=False, repr=False)
    _t_cruise: FloatArray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        q0 = np.atleast_1d(_finite('start', self.start))
        q1 = np.atleast_1d(_finite('goal', self.goal))
        if q0.ndim != 1 or q0.shape != q1.shape:
            raise LawError(f'start and goal must have the same shape (n,), got {q0.shape}, {q1.shape}')
        n = q0.shape[0]
        try:
            v = np.broadcast_to(_finite('v_max', self.v_max), (n,)).astype(np.float64)
            a = np.broadcast_to(_finite('a_max', self.a_max), (n,)).astype(np.float64)
        except ValueError as exc:
            if isinstance(exc, LawError):
                raise
            raise LawError(f'v_max and a_max must be scalars or shape ({n},)') from None
        if np.any(v <= 0):
            raise LawError(f'v_max must be > 0, got {self.v_max!r}')
        if np.any(a <= 0):
            raise LawError(f'a_max must be > 0, got {self.a_max!r}')
        if not np.isfinite(self.t_start):
            raise LawError(f't_start must be finite, got {self.t_start!r}')
        d = q1 - q0
        dist = np.abs(d)
        v_peak = np.minimum(v, np.sqrt(dist * a))      # triangular when v_max is not reached
        t_acc = v_peak / a
        with np.errstate(divide='ignore', invalid='ignore'):
            t_cruise = np.where(v_peak > 0, dist / np.where(v_peak > 0, v_peak, 1.0) - t_acc, 0.0)
        t_cruise = np.maximum(t_cruise, 0.0)           # rounding in the triangular case
        for name, value in (('_q0', q0), ('_dist', dist), ('_sign', np.sign(d)), ('_a', a),
                            ('_v_peak', v_peak), ('_t_acc', t_acc), ('_t_cruise', t_cruise)):
            object.__setattr__(self, name, value)

    @property
    def durations(self) -> FloatArray:
        """Motion time of each joint, shape (n,), s (0 for a joint already at its goal)."""
        return 2.0 * self._t_acc + self._t_cruise

    @property
    def peak_speeds(self) -> FloatArray:
        """Peak speed of each joint (v_max, or less when triangular), shape (n,), rad/s."""
        return self._v_peak.copy()

    @property
    def t_end(self) -> float:
        """Time at which every joint is at rest at its goal, s."""
        return float(self.t_start + np.max(self.durations, initial=0.0))

    def sample(self, t: float) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Reference (q, qd, qdd) at time t (s), each of shape (n,) (rad, rad/s, rad/s^2)."""
        tau = float(t) - float(self.t_start)
        a, vp, ta, tc = self._a, self._v_peak, self._t_acc, self._t_cruise
        total = 2.0 * ta + tc
        tr = total - tau                                  # time left
        in_acc = (tau >= 0) & (tau < ta)
        in_cruise = (tau >= ta) & (tau < ta + tc)
        in_dec = (tau >= ta + tc) & (tau < total)
        done = tau >= total
        s = np.select([in_acc, in_cruise, in_dec, done],
                      [0.5 * a * tau ** 2, 0.5 * a * ta ** 2 + vp * (tau - ta),
                       self._dist - 0.5 * a * tr ** 2, self._dist], 0.0)
        v = np.select([in_acc, in_cruise, in_dec], [a * tau, vp, a * tr], 0.0)
        acc = np.select([in_acc, in_dec], [a, -a], 0.0)
        sg = self._sign
        return self._q0 + sg * s, sg * v, sg * acc


# ----------------------------------------------------------------------------------------------
# Delayed-sample history.
# ----------------------------------------------------------------------------------------------

NS_PER_S = 1_000_000_000


def delay_steps(h: float, dt: float, *, rtol: float = 1e-9) -> int:
    """h / dt as an integer, for a delay h (s) that must be a multiple of the period dt (s).

    Raises:
        LawError: dt <= 0, h < 0, or h not an integer multiple of dt (within rtol of dt).
    """
    if not (np.isfinite(dt) and dt > 0):
        raise LawError(f'sample period dt must be > 0, got {dt!r}')
    if not (np.isfinite(h) and h >= 0):
        raise LawError(f'delay h must be >= 0, got {h!r}')
    steps = round(h / dt)
    if abs(h - steps * dt) > rtol * dt:
        raise LawError(f'delay h = {h!r} s is not an integer multiple of the sample period '
                       f'dt = {dt!r} s (h/dt = {h / dt!r})')
    return int(steps)


class StampedHistory:
    """Past samples keyed by integer nanosecond stamps, read back at stamp - h.

    Samples are pushed with strictly increasing stamps, nominally every ``period_ns``. A read at
    ``stamp_ns - delay_ns`` returns the newest sample whose stamp is <= that target plus
    ``tolerance_ns`` (default half a period, which absorbs stamp jitter and picks the sample on
    the grid point exactly when stamps lie on a grid); when no such sample exists yet (the
    history is shorter than the delay) it returns ``initial``. The delay must be an integer
    multiple of the period (the paper's Sec. 4 advice for a digital implementation).

    Args:
        period_ns: sample period, ns (> 0).
        initial: value returned before enough history exists (e.g. e(theta) = phi(theta) = 0),
            any shape; pushed values must have the same shape.
        max_delay_ns: the longest delay that will be read, ns (>= 0); older samples are dropped.
        tolerance_ns: see above; 0 <= tolerance_ns < period_ns.

    Raises:
        LawError: bad period, delay, tolerance or initial value.
    """

    def __init__(self, period_ns: int, initial: ArrayLike, *, max_delay_ns: int,
                 tolerance_ns: int | None = None) -> None:
        if not isinstance(period_ns, (int, np.integer)) or period_ns <= 0:
            raise LawError(f'period_ns must be an integer > 0, got {period_ns!r}')
        self._period = int(period_ns)
        self._check_delay('max_delay_ns', max_delay_ns)
        self._max_delay = int(max_delay_ns)
        tol = self._period // 2 if tolerance_ns is None else tolerance_ns
        if not isinstance(tol, (int, np.integer)) or not 0 <= tol < self._period:
            raise LawError(f'tolerance_ns must be an integer in [0, period_ns), got {tolerance_ns!r}')
        self._tol = int(tol)
        self._initial = _finite('initial', initial).copy()
        self._stamps: list[int] = []
        self._values: list[FloatArray] = []
        self._trimmed = False

    @property
    def period_ns(self) -> int:
        """Sample period, ns."""
        return self._period

    @property
    def max_delay_ns(self) -> int:
        """Longest delay that can be read, ns."""
        return self._max_delay

    def __len__(self) -> int:
        return len(self._stamps)

    def _check_delay(self, name: str, delay_ns: int) -> int:
        if not isinstance(delay_ns, (int, np.integer)) or delay_ns < 0:
            raise LawError(f'{name} must be an integer >= 0 (ns), got {delay_ns!r}')
        if delay_ns % self._period:
            raise LawError(f'{name} = {delay_ns} ns is not an integer multiple of the sample period '
                           f'{self._period} ns ({delay_ns / self._period:.6g} periods)')
        return int(delay_ns) // self._period

    def reset(self) -> None:
        """Forget every sample (e.g. after the clock jumps back)."""
        self._stamps.clear()
        self._values.clear()
        self._trimmed = False

    def push(self, stamp_ns: int, value: ArrayLike) -> None:
        """Store ``value`` at ``stamp_ns``.

        Raises:
            LawError: stamp not an integer, not newer than the last one, or value of the wrong
                shape or not finite.
        """
        if not isinstance(stamp_ns, (int, np.integer)):
            raise LawError(f'stamp_ns must be an integer (ns), got {stamp_ns!r}')
        if self._stamps and stamp_ns <= self._stamps[-1]:
            raise LawError(f'stamp_ns must increase: {stamp_ns} after {self._stamps[-1]} '
                           '(call reset() after a clock jump)')
        arr = _finite('value', value)
        if arr.shape != self._initial.shape:
            raise LawError(f'value must have shape {self._initial.shape}, got {arr.shape}')
        self._stamps.append(int(stamp_ns))
        self._values.append(arr.copy())
        # Keep the newest sample at or before (newest - max_delay); drop anything older.
        horizon = int(stamp_ns) - self._max_delay - self._period
        drop = bisect.bisect_right(self._stamps, horizon) - 1
        if drop > 0:
            del self._stamps[:drop]
            del self._values[:drop]
            self._trimmed = True

    def delayed(self, stamp_ns: int, delay_ns: int) -> FloatArray:
        """The sample at ``stamp_ns - delay_ns`` (or ``initial`` before the history starts).

        Raises:
            LawError: delay not a multiple of the period, negative, longer than max_delay_ns,
                or a target newer than the newest sample or older than the kept history.
        """
        self._check_delay('delay_ns', delay_ns)
        if delay_ns > self._max_delay:
            raise LawError(f'delay_ns = {delay_ns} exceeds max_delay_ns = {self._max_delay}')
        if not isinstance(stamp_ns, (int, np.integer)):
            raise LawError(f'stamp_ns must be an integer (ns), got {stamp_ns!r}')
        target = int(stamp_ns) - int(delay_ns)
        if self._stamps and target - self._tol > self._stamps[-1]:
            raise LawError(f'no sample yet at stamp {target} ns (newest is {self._stamps[-1]} ns)')
        idx = bisect.bisect_right(self._stamps, target + self._tol) - 1
        if idx < 0:
            if self._trimmed:
                raise LawError(f'stamp {target} ns is older than the kept history (from '
                               f'{self._stamps[0]} ns; max_delay_ns = {self._max_delay})')
            return self._initial.copy()
        return self._values[idx].copy()
