"""Control laws on (possibly delayed) measurements, behind one interface.

A law is called once per control tick with the tick time ``now_ns`` and the newest measurement
available to the controller (stamped ``measurement.stamp_ns`` <= ``now_ns``); it returns the effort
to apply from ``now_ns`` on and the reference sample it used.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Literal, Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from delay_plant import arm2dof
from delay_plant.plant import ns_to_s

from .errors import LawError
from .reference import ReferenceSample

FloatArray = NDArray[np.float64]
ReferenceFn = Callable[[float], ReferenceSample]


@dataclass(frozen=True)
class Measurement:
    """One joint-state sample: stamp (ns, acquisition time), q (rad) and qd (rad/s), shape (n,)."""

    stamp_ns: int
    position: FloatArray
    velocity: FloatArray


@dataclass(frozen=True)
class Command:
    """What a law returns for one tick: effort (shape (n,)) and the reference it tracked."""

    effort: FloatArray
    reference: ReferenceSample


class ControlLaw(Protocol):
    """The interface the controller node and the offline simulator call."""

    name: str

    def step(self, now_ns: int, measurement: Measurement) -> Command:
        ...  # pragma: no cover


def _gain_vector(value: ArrayLike, n: int, name: str) -> FloatArray:
    arr = np.broadcast_to(np.asarray(value, dtype=np.float64), (n,)).copy() \
        if np.ndim(value) == 0 else np.asarray(value, dtype=np.float64)
    if arr.shape != (n,):
        raise LawError(f'{name} must be a scalar or have {n} entries, got {np.shape(value)}')
    if not np.all(np.isfinite(arr)) or np.any(arr < 0):
        raise LawError(f'{name} must be finite and >= 0, got {arr.tolist()}')
    return arr


#: Where the computed-torque law evaluates the reference it compares the measurement with.
#: ``now``: q_r(t) - the standard controller, unaware of the delay; ``stamp``: q_r(t - d) at the
#: measurement's own stamp (delay-aware error, the convention of law (8)).
ReferenceTime = Literal['now', 'stamp']


@dataclass(frozen=True)
class ComputedTorqueLaw:
    """Inverse-dynamics PD on the measured state (Spong et al.; the paper's "standard controller").

    tau = M(q) (qdd_r(t) + kd (qd_r(t*) - qd) + kp (q_r(t*) - q)) + C(q, qd) qd + g(q),
    with (q, qd) the (delayed) measurement and t* = t (``now``) or its stamp (``stamp``).
    """

    params: arm2dof.Arm2DofParams
    kp: FloatArray
    kd: FloatArray
    reference: ReferenceFn
    reference_time: ReferenceTime = 'now'
    name: str = 'computed_torque'

    @classmethod
    def create(
        cls, params: arm2dof.Arm2DofParams, *, kp: ArrayLike, kd: ArrayLike,
        reference: ReferenceFn, reference_time: str = 'now',
    ) -> 'ComputedTorqueLaw':
        """Validate gains (scalars or per joint, 1/s^2 and 1/s) and build the law."""
        if reference_time not in ('now', 'stamp'):
            raise LawError(f"reference_time must be 'now' or 'stamp', got {reference_time!r}")
        n = len(arm2dof.JOINT_NAMES)
        return cls(params, _gain_vector(kp, n, 'kp'), _gain_vector(kd, n, 'kd'), reference,
                   reference_time)  # type: ignore[arg-type]

    def step(self, now_ns: int, measurement: Measurement) -> Command:
        ref_now = self.reference(ns_to_s(now_ns))
        ref_err = ref_now if self.reference_time == 'now' else \
            self.reference(ns_to_s(measurement.stamp_ns))
        q, qd = measurement.position, measurement.velocity
        qdd_cmd = ref_now.acceleration + self.kd * (ref_err.velocity - qd) + \
            self.kp * (ref_err.position - q)
        effort = arm2dof.inverse_dynamics(self.params, q, qd, qdd_cmd)
        return Command(effort=effort, reference=ref_now)
