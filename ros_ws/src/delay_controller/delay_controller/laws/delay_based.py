"""Gomez's delay-based law for independent motor joints, eqs. (11)-(12); law name ``delay_based``.

With e = q - q_r (rad; :func:`~delay_controller.laws.base.tracking_error`, the package's one sign
convention) sampled at the measurements' own stamps s (with no relay delay s is the tick time),
the armature voltage per joint is

    v(t) = u_pr(t) + u,   u = -(k1 e(s) + k2 e(s - h))                        (11)-(12)

with the model feedforward u_pr at the tick time t (``delay_plant.motor_joints.
feedforward_voltage``). The paper writes its error the other way round, e_p = q_d - q = -e, and
(12) as u = k1 e_p(t) + k2 e_p(t - h): the same numbers. With the paper's b1 = -r K_m / J_m < 0
the loop is damped by *positive* gains (k1, k2 > 0), as in its tuning (3, 2) and (215, 53) V/rad.

The intentional delay h is held inside the law in a :class:`~delay_controller.history.
StampedHistory` keyed by stamps; h must be a whole number of sample periods. Before h of history
exists, e(s - h) is the first error measured (constant initial history, the relay's convention).
All functions broadcast over joints: arrays of shape (n,) (or scalars).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Mapping

import numpy as np
from numpy.typing import ArrayLike

from delay_plant.motor_joints import MotorJointParams, MotorJointsPlant, feedforward_voltage
from delay_plant.plant import ns_to_s, period_ns_from_rate
from delay_plant.timebase import ns_from_seconds

from ..checks import broadcast_shape, finite_array
from ..errors import LawError
from ..history import StampedHistory
from ..references import ReferenceSample, reference_from_params
from .base import Command, FloatArray, Measurement, ReferenceFn, gain_vector, tracking_error

__all__ = ['DelayBasedLaw', 'build', 'delay_based_voltage', 'delay_based_voltage_paper',
           'joint_feedforward_voltage']


def delay_based_voltage(
    u_pr: ArrayLike, e_now: ArrayLike, e_delayed: ArrayLike, k1: ArrayLike, k2: ArrayLike
) -> FloatArray:
    """v = u_pr - k1 e(t) - k2 e(t - h), eqs. (11)-(12) with e = q - q_r.

    Args:
        u_pr: model feedforward, shape (n,), V.
        e_now: e(t) = q(t) - q_r(t), shape (n,), rad.
        e_delayed: e(t - h), shape (n,), rad.
        k1, k2: gains per joint (scalar or shape (n,)), V/rad.

    Returns:
        The armature voltage v, shape (n,), V.

    Raises:
        LawError: a value is not finite or the shapes do not broadcast.
    """
    arrs = {'u_pr': finite_array('u_pr', u_pr), 'e_now': finite_array('e_now', e_now),
            'e_delayed': finite_array('e_delayed', e_delayed), 'k1': finite_array('k1', k1),
            'k2': finite_array('k2', k2)}
    broadcast_shape(**arrs)
    return np.asarray(arrs['u_pr'] - arrs['k1'] * arrs['e_now'] - arrs['k2'] * arrs['e_delayed'],
                      dtype=np.float64)


def delay_based_voltage_paper(
    u_pr: ArrayLike, e_now: ArrayLike, e_delayed: ArrayLike, k1: ArrayLike, k2: ArrayLike
) -> FloatArray:
    """Eq. (12) as printed: v = u_pr + k1 e_p(t) + k2 e_p(t - h) with the paper's e_p = q_d - q
    (rad); :func:`delay_based_voltage` on e = -e_p (bit for bit: negation is exact)."""
    return delay_based_voltage(u_pr, -finite_array('e_now', e_now),
                               -finite_array('e_delayed', e_delayed), k1, k2)


def joint_feedforward_voltage(joints: tuple[MotorJointParams, ...], ref: ReferenceSample
                              ) -> FloatArray:
    """u_pr of eq. (11) at the reference sample ``ref``, shape (n,), V."""
    return feedforward_voltage(joints, ref.position, ref.velocity, ref.acceleration)


@dataclass
class DelayBasedLaw:
    """v = u_pr - (k1 e(s) + k2 e(s - h)) per joint (module docstring)."""

    joints: tuple[MotorJointParams, ...]
    k1: FloatArray
    k2: FloatArray
    h_ns: int
    period_ns: int
    reference: ReferenceFn
    name: str = 'delay_based'
    _history: StampedHistory | None = field(default=None, init=False, repr=False)
    _last_stamp: int | None = field(default=None, init=False, repr=False)

    def __post_init__(self) -> None:
        if self.h_ns <= 0:
            raise LawError(f'delay_based: h must be > 0 s, got {self.h_ns * 1e-9!r}')
        if self.h_ns % self.period_ns:
            raise LawError(f'delay_based: h = {self.h_ns * 1e-9:g} s is not a multiple of the '
                           f'sample period {self.period_ns * 1e-9:g} s')

    def step(self, now_ns: int, measurement: Measurement) -> Command:
        s = measurement.stamp_ns
        error = tracking_error(measurement.position, self.reference(ns_to_s(s)).position)
        if self._history is None:
            self._history = StampedHistory(self.period_ns, error, max_delay_ns=self.h_ns)
        if self._last_stamp is None or s > self._last_stamp:
            self._history.push(s, error)
            self._last_stamp = s
        delayed = self._history.delayed(s, self.h_ns)
        ref_now = self.reference(ns_to_s(now_ns))
        voltage = delay_based_voltage(joint_feedforward_voltage(self.joints, ref_now), error,
                                      delayed, self.k1, self.k2)
        return Command(effort=voltage, reference=ref_now)


def build(model: MotorJointsPlant, params: Mapping[str, Any]) -> DelayBasedLaw:
    """The law for the joints of ``model`` from its complete parameters (registry defaults
    merged): k1, k2 (V/rad), h (s), rate_hz (Hz), the reference and its trajectory_*."""
    joints = tuple(model.joints)
    n = len(joints)
    period_ns = period_ns_from_rate(float(params['rate_hz']))
    h = float(params['h'])
    return DelayBasedLaw(joints, gain_vector(params['k1'], n, 'k1', nonnegative=False),
                         gain_vector(params['k2'], n, 'k2', nonnegative=False),
                         ns_from_seconds(h), period_ns,
                         reference_from_params(params['reference'], params))
