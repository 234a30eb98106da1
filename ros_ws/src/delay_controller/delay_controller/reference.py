"""Reference trajectories q_r(t) with their first and second derivatives."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class ReferenceSample:
    """q_r, qd_r, qdd_r at one instant, each shape (n,) in rad, rad/s, rad/s^2."""

    position: FloatArray
    velocity: FloatArray
    acceleration: FloatArray


def bahrami_reference(t: float) -> ReferenceSample:
    """The reference of Bahrami & Namvar, Sec. VI: q_r(t) = [sin t, cos 2t] rad (t in s)."""
    return ReferenceSample(
        position=np.array([np.sin(t), np.cos(2.0 * t)]),
        velocity=np.array([np.cos(t), -2.0 * np.sin(2.0 * t)]),
        acceleration=np.array([-np.sin(t), -4.0 * np.cos(2.0 * t)]),
    )


def trapezoid_reference(*, start, goal, v_max, a_max, t_start: float = 0.0):
    """A trapezoidal-velocity rest-to-rest reference per joint (see gomez_laws)."""
    from .gomez_laws import TrapezoidalProfile
    profile = TrapezoidalProfile(start=start, goal=goal, v_max=v_max, a_max=a_max,
                                 t_start=t_start)

    def sample(t: float) -> ReferenceSample:
        q, qd, qdd = profile.sample(t)
        return ReferenceSample(position=np.asarray(q, dtype=np.float64),
                               velocity=np.asarray(qd, dtype=np.float64),
                               acceleration=np.asarray(qdd, dtype=np.float64))
    return sample


REFERENCES = {'bahrami': bahrami_reference}
