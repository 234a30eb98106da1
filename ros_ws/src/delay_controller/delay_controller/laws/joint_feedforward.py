"""Bahrami & Namvar's law (7)-(8) written in joint coordinates, law name ``joint_feedforward``::

    tau(t) = M(q_r(t)) (qdd_r(t) + K e_q(s)) + C(q_r(t), qd_r(t)) qd_r(t) + g(q_r(t)),
    e_q(s) = [q(s) - q_r(s); qd(s) - qd_r(s)]   (shape (2n,); K has shape (n, 2n)).

Since J^T(q_r) D vdot_r = M(q_r) qdd_r + C(q_r, qd_r) qd_r and J^T(q_r) g_c = g(q_r), this is law
(7) with its feedback written on the joint error instead of the non-minimal one: feedforward at
the (undelayed, known) reference, delayed feedback only.  Linearised along the reference it is
exactly x~' = A0(t) x~ + B K x~(t - d) (B = [0; I]; delay_tools.dde.linearization), the
model the corrected LMI (delay_tools.lmi.jensen) and the spectral design certify; their gains
files are written for this law.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np

from delay_plant import arm2dof
from delay_plant.models import Arm2DofPlant
from delay_plant.plant import ns_to_s

from ..references import reference_from_params
from .base import Command, FloatArray, Measurement, ReferenceFn, tracking_error
from .lmi_nonminimal import gain_matrix

__all__ = ['JointFeedforwardLaw', 'build']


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
        return np.concatenate((tracking_error(measurement.position, ref_s.position, check=False),
                               tracking_error(measurement.velocity, ref_s.velocity, check=False)))

    def step(self, now_ns: int, measurement: Measurement) -> Command:
        ref = self.reference(ns_to_s(now_ns))
        qdd = ref.acceleration + self.K @ self.error(measurement)
        effort = arm2dof.inverse_dynamics(self.params, ref.position, ref.velocity, qdd)
        return Command(effort=effort, reference=ref)


def build(model: Arm2DofPlant, params: Mapping[str, Any]) -> JointFeedforwardLaw:
    """The law for the arm ``model`` from its complete parameters (registry defaults merged):
    K (see :func:`~delay_controller.laws.lmi_nonminimal.gain_matrix`), reference."""
    return JointFeedforwardLaw(model.params, params['K'],
                               reference_from_params(params['reference'], params, trapezoid=False))
