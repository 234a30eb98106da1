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


REFERENCES = {'bahrami': bahrami_reference}
