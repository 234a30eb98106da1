"""Bahrami & Namvar's law (7)-(8) on the non-minimal model of the 2-DOF arm, law name
``lmi_nonminimal``::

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
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Mapping

import numpy as np
from numpy.typing import ArrayLike

from delay_plant import arm2dof
from delay_plant.models import Arm2DofPlant
from delay_plant.plant import ns_to_s

from ..errors import LawError
from ..references import reference_from_params
from .base import Command, FloatArray, Measurement, ReferenceFn, tracking_error

__all__ = ['NonminimalLmiLaw', 'VARIANT_SIZES', 'build', 'gain_matrix', 'generalized_position']

#: m, the size of the generalised position pi, per model variant.
VARIANT_SIZES = {'planar': 6, '3d': 12}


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
        if self.variant not in VARIANT_SIZES:
            raise LawError(f"variant must be 'planar' or '3d', got {self.variant!r}")
        m = VARIANT_SIZES[self.variant]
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
        return np.concatenate((tracking_error(pi, pi_r, check=False),
                               tracking_error(v, v_r, check=False)))

    def step(self, now_ns: int, measurement: Measurement) -> Command:
        ref = self.reference(ns_to_s(now_ns))
        J_r = arm2dof.nonminimal_jacobian(self.params, ref.position,
                                          variant=self.variant)  # type: ignore[arg-type]
        Jd_r = arm2dof.nonminimal_jacobian_dot(self.params, ref.position, ref.velocity,
                                               variant=self.variant)  # type: ignore[arg-type]
        vdot_r = J_r @ ref.acceleration + Jd_r @ ref.velocity
        f_d = self.D @ (vdot_r + self.K @ self.error(measurement)) + self.g_c
        return Command(effort=J_r.T @ f_d, reference=ref)


def build(model: Arm2DofPlant, params: Mapping[str, Any]) -> NonminimalLmiLaw:
    """The law for the arm ``model`` from its complete parameters (registry defaults merged):
    K, variant, inertia_fill, reference."""
    return NonminimalLmiLaw(model.params, params['K'],
                            reference_from_params(params['reference'], params, trapezoid=False),
                            variant=str(params['variant']),
                            inertia_fill=str(params['inertia_fill']))
