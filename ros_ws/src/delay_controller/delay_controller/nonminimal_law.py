"""Delay-robust tracking laws for the 2-DOF arm: Bahrami & Namvar's law (7)-(8) and a predictor.

``NonminimalLmiLaw`` (law name ``lmi_nonminimal``) - law (7)-(8) of the paper::

    tau(t)  = J^T(q_r(t)) f_d(t),    f_d(t) = D vdot_r(t) + D K e(s) + g_c,
    v_r     = J(q_r) qd_r,           vdot_r = J(q_r) qdd_r + Jdot(q_r, qd_r) qd_r,
    e(s)    = [pi(s) - pi_r(s); v(s) - v_r(s)],

with s the stamp of the (delayed) measurement the law was handed (s = t - d for a constant delay)
and the reference evaluated at that same stamp s, so e(s) is the error the plant really had at s.

Convention for pi and pi_r (the pseudo-angles alpha)
----------------------------------------------------
The paper defines pi = [p_1..p_n, alpha_1^1..alpha_n^n] with alpha_i^i the time integral of the
body-frame angular velocity omega_i^i, and pi_r(t) = int_0^t v_r.  Integrals of v are path
dependent in general, but for the planar arm every omega_i^i is the z rotation rate of link i, so
alpha_i = (absolute angle of link i about z) + const is a function of q alone: alpha_1 = q1,
alpha_2 = q1 + q2 (the constant is the same for pi and pi_r and cancels in pi - pi_r).  We use

    pi(q) = [p(q) (centre-of-mass positions, arm2dof.com_positions), alpha(q)],

and the very same map for pi_r = pi(q_r).  Why: (i) d pi/dt = J(q) qd = v exactly, so this is
the paper's pi (not an approximation) for the planar arm; (ii) pi(s) - pi_r(s) depends only on
q(s) and q_r(s), so the law needs no integrator state, cannot drift, and the controller stays a
memoryless function of (t, measurement) like every other law here; (iii) the p-part equals the
paper's p_r = phi_p(q_r) (Remark 2).  Integrating v and v_r numerically would give the same value
up to integration error (and a start-up offset if q(0) != q_r(0) - which the paper's definition
pi_r(0) = 0 silently assumes away).

Variants: ``planar`` (m = 6: p_i in the x-y plane, omega_iz) and ``3d`` (m = 12: p_i in R^3,
omega_i^i in R^3; alpha_i = [0, 0, absolute angle]), matching delay_tools.lmi.bahrami's D;
K has shape (m, 2m) (u = K e, the sign as synthesised: K = X Z^-1 is a stabilising, i.e.
"negative", feedback).

``JointFeedforwardLaw`` (law name ``joint_feedforward``) - law (7)-(8) in joint coordinates
------------------------------------------------------------------------------------------
    tau(t) = M(q_r(t)) (qdd_r(t) + K e_q(s)) + C(q_r(t), qd_r(t)) qd_r(t) + g(q_r(t)),
    e_q(s) = [q(s) - q_r(s); qd(s) - qd_r(s)]   (shape (2n,); K has shape (n, 2n)).

Since J^T(q_r) D vdot_r = M(q_r) qdd_r + C(q_r, qd_r) qd_r and J^T(q_r) g_c = g(q_r), this is law
(7) with its feedback written on the joint error instead of the non-minimal one: feedforward at
the (undelayed, known) reference, delayed feedback only.  Linearised along the reference it is
exactly x~' = A0(t) x~ + B K x~(t - d) (B = [0; I]; delay_tools.design.linearization), the
model the corrected LMI (delay_tools.lmi.jensen) and the spectral design certify; their gains
files are written for this law.

``PredictorLaw`` (law name ``predictor``) - a model-based predictor, beyond the paper
-------------------------------------------------------------------------------------
Computed torque on x_hat(t), the state predicted from the delayed x(s) by integrating the law's
nominal model over [s, t) with the efforts this law itself commanded on each tick in [s, t)
(kept in a buffer keyed by tick time, saturated as the plant will saturate them, RK4 with the
command held per tick, exactly as delay_plant.plant.PlantStepper integrates the plant).
Assumptions: the measurement delay is constant and known - either from the measurement's own
stamp (``delay`` < 0, default: horizon t - s) or given (``delay`` >= 0: horizon d); the input path
has no delay (the command sent at tick t is applied over [t, t + T)); the law runs once per tick of
the rate ``rate_hz``; the effort limit is known.  With zero model error x_hat(t) = x(t) up to
round-off, so the loop behaves like undelayed computed torque; model error makes x_hat biased (the
prediction is open loop over the horizon).  Cost: horizon / (T * prediction_stride) RK4 steps per
tick (``prediction_stride`` > 1 integrates over several ticks per RK4 step with their mean effort).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field
from typing import Any, Callable, Mapping

import numpy as np
from numpy.typing import ArrayLike, NDArray

from delay_plant import arm2dof
from delay_plant.integrator import rk4_step
from delay_plant.models import Arm2DofPlant, PlantModel
from delay_plant.plant import ns_to_s, period_ns_from_rate

from .errors import LawError
from .laws import Command, Measurement, _gain_vector
from .reference import REFERENCES, ReferenceSample

FloatArray = NDArray[np.float64]
ReferenceFn = Callable[[float], ReferenceSample]

_M = {'planar': 6, '3d': 12}


def generalized_position(params: arm2dof.Arm2DofParams, q: ArrayLike, *,
                         variant: str = 'planar') -> FloatArray:
    """pi(q) = [CoM positions, alpha(q)] (see the module docstring), shape (m,)."""
    q = np.asarray(q, dtype=np.float64)
    p = arm2dof.com_positions(params, q)
    a1, a2 = float(q[0]), float(q[0] + q[1])
    if variant == 'planar':
        return np.array([p[0, 0], p[0, 1], p[1, 0], p[1, 1], a1, a2])
    if variant == '3d':
        return np.concatenate((p[0], p[1], [0.0, 0.0, a1], [0.0, 0.0, a2]))
    raise LawError(f"variant must be 'planar' or '3d', got {variant!r}")


def gain_matrix(value: Any, m: int) -> FloatArray:
    """K of shape (m, 2m) (u = K e: a stabilising K is "negative") from a flat row-major list
    (2 m^2 numbers), a nested list, two numbers [a, b] meaning K = [a I, b I] (e.g. [-16, -8]:
    a PD on each coordinate) or 2m numbers [a_1..a_m, b_1..b_m] meaning [diag(a), diag(b)]."""
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise LawError(f'K must be a numeric matrix or list, got {value!r}') from None
    if arr.ndim == 1 and arr.size == 2:
        arr = np.hstack((arr[0] * np.eye(m), arr[1] * np.eye(m)))
    elif arr.ndim == 1 and arr.size == 2 * m:
        arr = np.hstack((np.diag(arr[:m]), np.diag(arr[m:])))
    elif arr.ndim == 1 and arr.size == 2 * m * m:
        arr = arr.reshape(m, 2 * m)
    if arr.shape != (m, 2 * m) or not np.all(np.isfinite(arr)):
        raise LawError(f'K must be ({m}, {2 * m}) (nested or {2 * m * m} numbers row-major), '
                       f'[a, b] or [a_1..a_{m}, b_1..b_{m}], with finite entries; got shape '
                       f'{np.shape(value)}')
    return arr


@dataclass(frozen=True)
class NonminimalLmiLaw:
    """Law (7)-(8) of Bahrami & Namvar on the non-minimal model (module docstring)."""

    params: arm2dof.Arm2DofParams
    K: FloatArray
    reference: ReferenceFn
    variant: str = 'planar'
    inertia_fill: str = 'isotropic'
    name: str = 'lmi_nonminimal'
    D: FloatArray = field(init=False, repr=False)
    g_c: FloatArray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        if self.variant not in _M:
            raise LawError(f"variant must be 'planar' or '3d', got {self.variant!r}")
        m = _M[self.variant]
        object.__setattr__(self, 'K', gain_matrix(self.K, m))
        try:
            D = arm2dof.nonminimal_inertia(self.params, variant=self.variant,  # type: ignore
                                           inertia_fill=self.inertia_fill)  # type: ignore
        except Exception as exc:  # ModelError: bad inertia_fill
            raise LawError(str(exc)) from None
        object.__setattr__(self, 'D', D)
        object.__setattr__(self, 'g_c', arm2dof.nonminimal_gravity(
            self.params, variant=self.variant))  # type: ignore[arg-type]

    def error(self, measurement: Measurement) -> FloatArray:
        """e(s) = [pi(q(s)) - pi(q_r(s)); J(q(s)) qd(s) - J(q_r(s)) qd_r(s)], shape (2m,)."""
        ref_s = self.reference(ns_to_s(measurement.stamp_ns))
        q, qd = measurement.position, measurement.velocity
        v = arm2dof.nonminimal_jacobian(self.params, q, variant=self.variant) @ qd  # type: ignore
        v_r = arm2dof.nonminimal_jacobian(self.params, ref_s.position,
                                          variant=self.variant) @ ref_s.velocity  # type: ignore
        pi = generalized_position(self.params, q, variant=self.variant)
        pi_r = generalized_position(self.params, ref_s.position, variant=self.variant)
        return np.concatenate((pi - pi_r, v - v_r))

    def step(self, now_ns: int, measurement: Measurement) -> Command:
        ref = self.reference(ns_to_s(now_ns))
        J_r = arm2dof.nonminimal_jacobian(self.params, ref.position,
                                          variant=self.variant)  # type: ignore[arg-type]
        Jd_r = arm2dof.nonminimal_jacobian_dot(self.params, ref.position, ref.velocity,
                                               variant=self.variant)  # type: ignore[arg-type]
        vdot_r = J_r @ ref.acceleration + Jd_r @ ref.velocity
        f_d = self.D @ (vdot_r + self.K @ self.error(measurement)) + self.g_c
        return Command(effort=J_r.T @ f_d, reference=ref)


@dataclass(frozen=True)
class JointFeedforwardLaw:
    """Law (7)-(8) in joint coordinates (module docstring): reference feedforward + K e_q(s)."""

    params: arm2dof.Arm2DofParams
    K: FloatArray
    reference: ReferenceFn
    name: str = 'joint_feedforward'

    def __post_init__(self) -> None:
        object.__setattr__(self, 'K', gain_matrix(self.K, 2))

    def error(self, measurement: Measurement) -> FloatArray:
        """e_q(s) = [q(s) - q_r(s); qd(s) - qd_r(s)], shape (2n,), s = the measurement's stamp."""
        ref_s = self.reference(ns_to_s(measurement.stamp_ns))
        return np.concatenate((measurement.position - ref_s.position,
                               measurement.velocity - ref_s.velocity))

    def step(self, now_ns: int, measurement: Measurement) -> Command:
        ref = self.reference(ns_to_s(now_ns))
        qdd = ref.acceleration + self.K @ self.error(measurement)
        return Command(effort=arm2dof.inverse_dynamics(self.params, ref.position, ref.velocity, qdd),
                       reference=ref)


@dataclass
class PredictorLaw:
    """Computed torque on the model-predicted current state (module docstring)."""

    model: Arm2DofPlant
    kp: FloatArray
    kd: FloatArray
    reference: ReferenceFn
    period_ns: int
    delay_ns: int = -1            #: < 0: horizon from the measurement's stamp
    effort_limit: FloatArray = field(default_factory=lambda: np.full(2, np.inf))
    prediction_stride: int = 1
    name: str = 'predictor'
    _buffer: deque = field(default_factory=deque, init=False, repr=False)
    _first_ns: int | None = field(default=None, init=False, repr=False)

    def predict(self, now_ns: int, measurement: Measurement) -> FloatArray:
        """x_hat(now) from x(s) and the buffered commands of the ticks in [s, now)."""
        s = measurement.stamp_ns
        if self.delay_ns >= 0:
            first = now_ns if self._first_ns is None else self._first_ns
            s = min(now_ns, max(first, now_ns - self.delay_ns))
        while self._buffer and self._buffer[0][0] < s:   # stamps only move forward
            self._buffer.popleft()
        x = np.concatenate((measurement.position, measurement.velocity)).astype(np.float64)
        steps = (now_ns - s) // self.period_ns
        if steps <= 0:
            return x
        efforts = {t: u for t, u in self._buffer}
        zero = np.zeros(len(self.kp))
        us = [efforts.get(s + i * self.period_ns, zero) for i in range(steps)]
        T = ns_to_s(self.period_ns)
        f = self.model.derivative
        stride = self.prediction_stride
        t = ns_to_s(s)
        for i in range(0, steps, stride):
            chunk = us[i:i + stride]
            u = chunk[0] if len(chunk) == 1 else np.mean(chunk, axis=0)
            x = rk4_step(f, t, x, u, T * len(chunk), scalar=True)
            t += T * len(chunk)
        return x

    def step(self, now_ns: int, measurement: Measurement) -> Command:
        if self._first_ns is None:
            self._first_ns = now_ns
        x_hat = self.predict(now_ns, measurement)
        n = len(self.kp)
        q, qd = x_hat[:n], x_hat[n:]
        ref = self.reference(ns_to_s(now_ns))
        qdd_cmd = ref.acceleration + self.kd * (ref.velocity - qd) + self.kp * (ref.position - q)
        effort = arm2dof.inverse_dynamics(self.model.params, q, qd, qdd_cmd)
        applied = np.clip(effort, -self.effort_limit, self.effort_limit)
        if not np.all(np.isfinite(applied)):
            applied = np.zeros(n)
        self._buffer.append((now_ns, applied))
        return Command(effort=effort, reference=ref)


# ----------------------------------------------------------------------------------------------
# Factories (to be registered in delay_controller.factory.LAW_FACTORIES)
# ----------------------------------------------------------------------------------------------

#: Default K = [-16 I, -8 I]: a PD with wn = 4 rad/s on every generalised coordinate (linear
#: delay margin 0.647 / 4 = 0.16 s); a gains file from ``lmi synth`` replaces it.
NONMINIMAL_DEFAULTS: dict[str, Any] = {
    'K': [-16.0, -8.0], 'variant': 'planar', 'inertia_fill': 'isotropic', 'reference': 'bahrami',
}
#: Default K = [-16 I, -8 I] (the same PD as the computed-torque default); gains files from
#: ``lmi synth --formulation jensen`` and ``margin design`` replace it.
JOINT_FEEDFORWARD_DEFAULTS: dict[str, Any] = {'K': [-16.0, -8.0], 'reference': 'bahrami'}
PREDICTOR_DEFAULTS: dict[str, Any] = {
    'kp': [16.0, 16.0], 'kd': [8.0, 8.0], 'reference': 'bahrami', 'delay': -1.0,
    'rate_hz': 1000.0, 'effort_limit': [50.0, 50.0], 'prediction_stride': 1.0,
}


def _merge(name: str, defaults: Mapping[str, Any], params: Mapping[str, Any]) -> dict[str, Any]:
    unknown = set(params) - set(defaults)
    if unknown:
        raise LawError(f'unknown {name} parameter(s): {sorted(unknown)}; known: {sorted(defaults)}')
    return {**defaults, **params}


def _reference(name: str) -> ReferenceFn:
    try:
        return REFERENCES[name]
    except KeyError:
        raise LawError(f'unknown reference {name!r}; known: {sorted(REFERENCES)}') from None


def make_nonminimal_law(model: PlantModel, params: Mapping[str, Any]) -> NonminimalLmiLaw:
    """``lmi_nonminimal`` for the arm2dof model: params K, variant, inertia_fill, reference."""
    if not isinstance(model, Arm2DofPlant):
        raise LawError(f"controller 'lmi_nonminimal' needs the arm2dof model, got "
                       f"{getattr(model, 'name', model)!r}")
    merged = _merge('lmi_nonminimal', NONMINIMAL_DEFAULTS, params)
    return NonminimalLmiLaw(model.params, merged['K'], _reference(merged['reference']),
                            variant=str(merged['variant']),
                            inertia_fill=str(merged['inertia_fill']))


def make_joint_feedforward_law(model: PlantModel, params: Mapping[str, Any]
                               ) -> JointFeedforwardLaw:
    """``joint_feedforward`` for the arm2dof model: params K (see :func:`gain_matrix`),
    reference."""
    if not isinstance(model, Arm2DofPlant):
        raise LawError(f"controller 'joint_feedforward' needs the arm2dof model, got "
                       f"{getattr(model, 'name', model)!r}")
    merged = _merge('joint_feedforward', JOINT_FEEDFORWARD_DEFAULTS, params)
    return JointFeedforwardLaw(model.params, merged['K'], _reference(merged['reference']))


def make_predictor_law(model: PlantModel, params: Mapping[str, Any]) -> PredictorLaw:
    """``predictor`` for the arm2dof model: kp, kd, reference, delay (s, < 0: from the stamps),
    rate_hz, effort_limit (N m, the plant's saturation), prediction_stride (ticks per RK4 step)."""
    if not isinstance(model, Arm2DofPlant):
        raise LawError(f"controller 'predictor' needs the arm2dof model, got "
                       f"{getattr(model, 'name', model)!r}")
    merged = _merge('predictor', PREDICTOR_DEFAULTS, params)
    n = len(model.joint_names)
    try:
        period_ns = period_ns_from_rate(float(merged['rate_hz']))
    except Exception as exc:
        raise LawError(str(exc)) from None
    delay = float(merged['delay'])
    if not math.isfinite(delay):
        raise LawError(f'delay must be finite, got {delay!r}')
    limit = np.broadcast_to(np.asarray(merged['effort_limit'], dtype=np.float64), (n,)).copy()
    if np.any(~(limit > 0)):
        raise LawError(f'effort_limit must be > 0, got {limit.tolist()}')
    stride_value = float(merged['prediction_stride'])   # a float parameter for the node
    stride = int(round(stride_value)) if math.isfinite(stride_value) else 0
    if stride < 1 or abs(stride - stride_value) > 1e-9:
        raise LawError(f'prediction_stride must be a whole number >= 1, got {stride_value}')
    return PredictorLaw(model, _gain_vector(merged['kp'], n, 'kp'),
                        _gain_vector(merged['kd'], n, 'kd'), _reference(merged['reference']),
                        period_ns, int(round(delay * 1e9)) if delay >= 0 else -1, limit, stride)
