"""Gomez's PD comparison law for independent motor joints, eqs. (11) and (13); law name ``pd``.

With e = q - q_r (rad; :func:`~delay_controller.laws.base.tracking_error`) sampled at the
measurements' own stamps s, the armature voltage per joint is

    v(t) = u_pr(t) + u,   u = -(kp e(s) + kd e'(s)),                          (11), (13)
    e'(s) = (e(s) - e(s_prev)) / (s - s_prev),

the derivative by a backward difference of consecutive measurements (zero for the first one; when
the relay repeats a sample the last derivative is kept). The paper's e_p = q_d - q = -e and
u = kp e_p + kd e_p' give the same numbers. Gains per joint: kp in V/rad, kd in V s/rad (the
comparison of Sec. 3 uses kp = k1, kd = k2 of the delay-based law); the output in V.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Mapping

import numpy as np
from numpy.typing import ArrayLike

from delay_plant.motor_joints import MotorJointParams, MotorJointsPlant
from delay_plant.plant import ns_to_s

from ..checks import broadcast_shape, finite_array
from ..errors import LawError
from ..references import reference_from_params
from .base import Command, FloatArray, Measurement, ReferenceFn, gain_vector, tracking_error
from .delay_based import joint_feedforward_voltage

__all__ = ['PDLaw', 'build', 'pd_voltage', 'pd_voltage_paper']


def pd_voltage(
    u_pr: ArrayLike, e: ArrayLike, e_prev: ArrayLike, dt: float, kp: ArrayLike, kd: ArrayLike
) -> FloatArray:
    """v = u_pr - kp e - kd (e - e_prev) / dt, eq. (13) with e = q - q_r and a backward-difference
    e'.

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
    arrs = {'u_pr': finite_array('u_pr', u_pr), 'e': finite_array('e', e),
            'e_prev': finite_array('e_prev', e_prev), 'kp': finite_array('kp', kp),
            'kd': finite_array('kd', kd)}
    broadcast_shape(**arrs)
    de = (arrs['e'] - arrs['e_prev']) / float(dt)
    return np.asarray(arrs['u_pr'] - arrs['kp'] * arrs['e'] - arrs['kd'] * de, dtype=np.float64)


def pd_voltage_paper(
    u_pr: ArrayLike, e: ArrayLike, e_prev: ArrayLike, dt: float, kp: ArrayLike, kd: ArrayLike
) -> FloatArray:
    """Eq. (13) as printed: v = u_pr + kp e_p + kd (e_p - e_p,prev) / dt with the paper's
    e_p = q_d - q (rad); :func:`pd_voltage` on e = -e_p (bit for bit: negation is exact)."""
    return pd_voltage(u_pr, -finite_array('e', e), -finite_array('e_prev', e_prev), dt, kp, kd)


@dataclass
class PDLaw:
    """v = u_pr - (kp e + kd e') per joint, e' by backward differences (module docstring)."""

    joints: tuple[MotorJointParams, ...]
    kp: FloatArray
    kd: FloatArray
    reference: ReferenceFn
    name: str = 'pd'
    _previous: tuple[int, FloatArray] | None = field(default=None, init=False, repr=False)
    _derivative: FloatArray | None = field(default=None, init=False, repr=False)

    def step(self, now_ns: int, measurement: Measurement) -> Command:
        s = measurement.stamp_ns
        error = tracking_error(measurement.position, self.reference(ns_to_s(s)).position)
        ref_now = self.reference(ns_to_s(now_ns))
        u_pr = joint_feedforward_voltage(self.joints, ref_now)
        if self._previous is None:
            self._previous = (s, error)
            self._derivative = np.zeros_like(error)
        if s > self._previous[0]:
            dt = ns_to_s(s - self._previous[0])
            voltage = pd_voltage(u_pr, error, self._previous[1], dt, self.kp, self.kd)
            self._derivative = (error - self._previous[1]) / dt
            self._previous = (s, error)
        else:  # first sample, or the same sample again: keep the last derivative
            assert self._derivative is not None  # set with the first sample
            voltage = u_pr - self.kp * error - self.kd * self._derivative
        return Command(effort=np.asarray(voltage, dtype=np.float64), reference=ref_now)


def build(model: MotorJointsPlant, params: Mapping[str, Any]) -> PDLaw:
    """The law for the joints of ``model`` from its complete parameters (registry defaults
    merged): kp (V/rad), kd (V s/rad), the reference and its trajectory_*."""
    joints = tuple(model.joints)
    n = len(joints)
    return PDLaw(joints, gain_vector(params['kp'], n, 'kp', nonnegative=False),
                 gain_vector(params['kd'], n, 'kd', nonnegative=False),
                 reference_from_params(params['reference'], params))
