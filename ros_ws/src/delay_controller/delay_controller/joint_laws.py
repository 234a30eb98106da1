"""Independent-joint laws of Gomez on (possibly delayed) position measurements.

Both laws work on the error sampled at the measurements' own stamps, e(s) = q_d(s) - q(s)
(rad; with no relay delay s is the tick time), and add the model feedforward u_pr at the tick
time t (eq. (11)):

* ``delay_based`` (eq. (12)): v = u_pr(t) + k1 e(s) + k2 e(s - h); the intentional delay h is
  held inside the law in a buffer keyed by stamps; h must be a whole number of sample periods.
  Before h of history exists, e(s - h) is the first error measured (constant initial history,
  the same convention as the relay's).
* ``pd`` (eq. (13)): v = u_pr(t) + kp e(s) + kd (e(s) - e(s_prev)) / (s - s_prev), the derivative
  by a backward difference of consecutive measurements (zero for the first one; when the relay
  repeats a sample the last derivative is kept).

Gains are per joint, in V/rad (kd in V s/rad); the output is the armature voltage (V).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np
from numpy.typing import NDArray

from delay_plant.motor_joints import MotorJointParams, feedforward_voltage
from delay_plant.plant import ns_to_s

from .errors import LawError
from .gomez_laws import StampedHistory, delay_based_voltage, pd_voltage, tracking_error
from .laws import Command, Measurement
from .reference import ReferenceSample

FloatArray = NDArray[np.float64]
ReferenceFn = Callable[[float], ReferenceSample]


def _feedforward(joints: tuple[MotorJointParams, ...], ref: ReferenceSample) -> FloatArray:
    return feedforward_voltage(joints, ref.position, ref.velocity, ref.acceleration)


@dataclass
class DelayBasedLaw:
    """v = u_pr + k1 e(s) + k2 e(s - h) per joint (Gomez eqs. (11)-(12))."""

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
        error = tracking_error(self.reference(ns_to_s(s)).position, measurement.position)
        if self._history is None:
            self._history = StampedHistory(self.period_ns, error, max_delay_ns=self.h_ns)
        if self._last_stamp is None or s > self._last_stamp:
            self._history.push(s, error)
            self._last_stamp = s
        delayed = self._history.delayed(s, self.h_ns)
        ref_now = self.reference(ns_to_s(now_ns))
        voltage = delay_based_voltage(_feedforward(self.joints, ref_now), error, delayed,
                                      self.k1, self.k2)
        return Command(effort=voltage, reference=ref_now)


@dataclass
class PDLaw:
    """v = u_pr + kp e + kd de/dt per joint, de/dt by backward differences (Gomez eq. (13))."""

    joints: tuple[MotorJointParams, ...]
    kp: FloatArray
    kd: FloatArray
    reference: ReferenceFn
    name: str = 'pd'
    _previous: tuple[int, FloatArray] | None = field(default=None, init=False, repr=False)
    _derivative: FloatArray | None = field(default=None, init=False, repr=False)

    def step(self, now_ns: int, measurement: Measurement) -> Command:
        s = measurement.stamp_ns
        error = tracking_error(self.reference(ns_to_s(s)).position, measurement.position)
        ref_now = self.reference(ns_to_s(now_ns))
        u_pr = _feedforward(self.joints, ref_now)
        if self._previous is None:
            self._previous = (s, error)
            self._derivative = np.zeros_like(error)
        if s > self._previous[0]:
            dt = ns_to_s(s - self._previous[0])
            voltage = pd_voltage(u_pr, error, self._previous[1], dt, self.kp, self.kd)
            self._derivative = (error - self._previous[1]) / dt
            self._previous = (s, error)
        else:  # first sample, or the same sample again: keep the last derivative
            voltage = u_pr + self.kp * error + self.kd * self._derivative
        return Command(effort=np.asarray(voltage, dtype=np.float64), reference=ref_now)
