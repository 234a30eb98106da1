"""Independent DC-motor joints of Gomez, eq. (2), and their error dynamics (Sec. 3).

Each joint i obeys

    J_m q_i'' + B_m q_i' = r K_m v_i - r^2 tau_i(t),                          (2)

with q_i the joint angle (rad), v_i the armature voltage (V) and tau_i the load torque (N m)
that the rest of the arm exerts on the joint. The joints do not interact.

State layout everywhere: x = [q_1..q_n, qd_1..qd_n] (rad, rad/s); input u = [v_1..v_n] (V).

Units of K_m: eq. (2) multiplies K_m by a *voltage*, so K_m is used here as the coefficient in
N m/V. The paper's Table 1 labels the column "Nm/A" (a torque constant, which would need a current
input or a division by the armature resistance). The printed number is taken as the eq. (2)
coefficient, unchanged; nothing below depends on the label.

Error dynamics (Sec. 3): with e = q_d - q and v = u_pr + u,

    e'' = a2 e' + a1 e + b1 u + (r^2 / J_m) tau,  a1 = 0, a2 = -B_m/J_m, b1 = -r K_m/J_m,

i.e. x = [e, e'] obeys eq. (3) x' = A x + B u + eta with eta = [0, r^2 tau / J_m].
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Mapping, Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .errors import ModelError

FloatArray = NDArray[np.float64]

MODEL_NAME = 'motor_joints'


@dataclass(frozen=True)
class MotorJointParams:
    """Constants of one joint actuator of eq. (2) (SI units; values as in the paper's Table 1)."""

    J_m: float  #: total inertia of motor and gear, kg m^2
    B_m: float  #: viscous damping coefficient, N m s/rad
    K_m: float  #: motor constant multiplying the voltage in eq. (2), N m/V (Table 1 says Nm/A)
    r: float    #: gear ratio of the motor-to-link coupling (dimensionless, r < 1 reduces)

    def __post_init__(self) -> None:
        for name in ('J_m', 'B_m', 'K_m', 'r'):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) \
                    or not np.isfinite(value):
                raise ModelError(f'motor joint parameter {name} must be a finite number, got {value!r}')
        if not self.J_m > 0:
            raise ModelError(f'motor joint parameter J_m must be > 0, got {self.J_m!r}')
        if self.B_m < 0:
            raise ModelError(f'motor joint parameter B_m must be >= 0, got {self.B_m!r}')
        if not self.K_m > 0:
            raise ModelError(f'motor joint parameter K_m must be > 0, got {self.K_m!r}')
        if not self.r > 0:
            raise ModelError(f'motor joint parameter r must be > 0, got {self.r!r}')


#: Table 1 of the paper (PUMA joints 1 and 2; from Armstrong et al. 1986, Corke and
#: Armstrong-Helouvry 1994). The text extraction of the table is clean: five columns per row,
#: both rows complete. r_1 = 0.01597 = 1/62.6 and r_2 = 0.0093 ~ 1/107.8 match the PUMA 560 gear
#: ratios; J_m = 1.1407, 4.7142 match the link-side motor inertias 1.14, 4.71 kg m^2 of
#: Armstrong et al. K_m = 23.125 is printed for both joints.
PUMA_JOINTS: tuple[MotorJointParams, MotorJointParams] = (
    MotorJointParams(J_m=1.1407, B_m=3.45, K_m=23.125, r=0.01597),
    MotorJointParams(J_m=4.7142, B_m=8.53, K_m=23.125, r=0.0093),
)

#: The paper's tuning (Sec. 3, "Numerical experiment"): (k1, k2) per joint in V/rad,
#: sigma = 0.2 1/s, h = 0.1 s.
PUMA_GAINS: tuple[tuple[float, float], tuple[float, float]] = ((3.0, 2.0), (215.0, 53.0))
PUMA_SIGMA: float = 0.2
PUMA_DELAY: float = 0.1


@dataclass(frozen=True)
class LoadTorque:
    """Load torque tau_i(t) = amplitude * sin(omega * t + phase), the same on every joint (N m).

    The paper's experiment uses tau_i(t) = sin(10 t) (amplitude 1, omega 10 rad/s; no unit is
    printed, N m is assumed).
    """

    amplitude: float = 0.0  #: N m
    omega: float = 0.0      #: rad/s
    phase: float = 0.0      #: rad

    def __post_init__(self) -> None:
        for name in ('amplitude', 'omega', 'phase'):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) \
                    or not np.isfinite(value):
                raise ModelError(f'load torque {name} must be a finite number, got {value!r}')

    @property
    def bound(self) -> float:
        """sup_t |tau_i(t)|, N m."""
        return abs(float(self.amplitude))

    def __call__(self, t: float, n: int) -> FloatArray:
        """tau(t) for n joints, shape (n,), N m."""
        if self.amplitude == 0.0:
            return np.zeros(n)
        return np.full(n, self.amplitude * np.sin(self.omega * t + self.phase))


#: Named load torques selectable by the ``disturbance`` override.
LOAD_TORQUES: dict[str, LoadTorque] = {
    'zero': LoadTorque(),
    'sin10': LoadTorque(amplitude=1.0, omega=10.0),
}


def load_torque(name: str) -> LoadTorque:
    """The named load torque ('zero' or 'sin10').

    Raises:
        ModelError: unknown name.
    """
    try:
        return LOAD_TORQUES[name]
    except (KeyError, TypeError):
        raise ModelError(
            f'unknown disturbance {name!r}; known: {sorted(LOAD_TORQUES)}') from None


def _joint_names(n: int) -> tuple[str, ...]:
    return tuple(f'joint{i + 1}' for i in range(n))


@dataclass(frozen=True)
class MotorJointsPlant:
    """n independent joints of eq. (2) as a ``PlantModel``; input = armature voltages (V)."""

    joints: tuple[MotorJointParams, ...] = PUMA_JOINTS
    load: LoadTorque = LoadTorque()
    name: str = MODEL_NAME
    joint_names: tuple[str, ...] = field(init=False)
    _J: FloatArray = field(init=False, repr=False, compare=False)
    _B: FloatArray = field(init=False, repr=False, compare=False)
    _rK: FloatArray = field(init=False, repr=False, compare=False)
    _r2: FloatArray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        joints = tuple(self.joints)
        if not joints or not all(isinstance(j, MotorJointParams) for j in joints):
            raise ModelError(f'joints must be a non-empty sequence of MotorJointParams, got {joints!r}')
        if not isinstance(self.load, LoadTorque):
            raise ModelError(f'load must be a LoadTorque, got {self.load!r}')
        object.__setattr__(self, 'joints', joints)
        object.__setattr__(self, 'joint_names', _joint_names(len(joints)))
        object.__setattr__(self, '_J', np.array([j.J_m for j in joints]))
        object.__setattr__(self, '_B', np.array([j.B_m for j in joints]))
        object.__setattr__(self, '_rK', np.array([j.r * j.K_m for j in joints]))
        object.__setattr__(self, '_r2', np.array([j.r ** 2 for j in joints]))

    @property
    def n(self) -> int:
        """Number of joints."""
        return len(self.joints)

    def derivative(self, t: float, x: FloatArray, u: FloatArray) -> FloatArray:
        """dx/dt at time t (s) for x = [q, qd] (shape (2n,)) and voltages u (shape (n,), V).

        Raises:
            ModelError: x or u has the wrong shape.
        """
        n = self.n
        x = np.asarray(x, dtype=np.float64)
        u = np.asarray(u, dtype=np.float64)
        if x.shape != (2 * n,):
            raise ModelError(f'x must have shape ({2 * n},), got {x.shape}')
        if u.shape != (n,):
            raise ModelError(f'u must have shape ({n},), got {u.shape}')
        qd = x[n:]
        qdd = (self._rK * u - self._r2 * self.load(t, n) - self._B * qd) / self._J
        return np.concatenate((qd, qdd))


_PARAM_KEYS = ('J_m', 'B_m', 'K_m', 'r')
_LOAD_KEYS = ('disturbance_amplitude', 'disturbance_omega')


def _per_joint(key: str, value: object, n: int) -> list[float]:
    arr = np.atleast_1d(np.asarray(value, dtype=np.float64))
    if arr.ndim != 1 or arr.size not in (1, n):
        raise ModelError(f'motor_joints parameter {key} must be a number or {n} numbers, got {value!r}')
    return [float(v) for v in np.broadcast_to(arr, (n,))]


def make_motor_joints(overrides: Mapping[str, object]) -> MotorJointsPlant:
    """Build a :class:`MotorJointsPlant` from the PUMA defaults and ``overrides``.

    Recognised keys:
        ``J_m``, ``B_m``, ``K_m``, ``r``: a number (applied to every joint) or one number per
        joint; a list of another length than 2 sets the number of joints, and then all four
        keys must be given (numbers or lists of that length).
        ``disturbance``: ``'zero'`` (default) or ``'sin10'``.
        ``disturbance_amplitude`` (N m), ``disturbance_omega`` (rad/s): override the chosen
        disturbance's sinusoid.

    Raises:
        ModelError: unknown key or bad value.
    """
    unknown = set(overrides) - set(_PARAM_KEYS) - set(_LOAD_KEYS) - {'disturbance'}
    if unknown:
        raise ModelError(f'unknown motor_joints parameter(s): {sorted(unknown)}')
    sizes: set[int] = set()
    for key in _PARAM_KEYS:
        if key in overrides:
            size = np.atleast_1d(np.asarray(overrides[key], dtype=object)).size
            if size > 1:
                sizes.add(size)
    if len(sizes) > 1:
        raise ModelError(f'motor_joints per-joint lists must have one length, got {sorted(sizes)}')
    n = sizes.pop() if sizes else len(PUMA_JOINTS)
    if n != len(PUMA_JOINTS):
        missing = [key for key in _PARAM_KEYS if key not in overrides]
        if missing:
            raise ModelError(f'motor_joints with {n} joints needs {missing} too (defaults are '
                             f'the {len(PUMA_JOINTS)} PUMA joints)')
    columns = {key: [float(getattr(j, key)) for j in PUMA_JOINTS] for key in _PARAM_KEYS}
    for key in _PARAM_KEYS:
        if key in overrides:
            try:
                columns[key] = _per_joint(key, overrides[key], n)
            except ModelError:
                raise
            except (TypeError, ValueError):
                raise ModelError(f'motor_joints parameter {key} must be numeric, got '
                                 f'{overrides[key]!r}') from None
    joints = tuple(MotorJointParams(**{k: columns[k][i] for k in _PARAM_KEYS}) for i in range(n))
    load = load_torque(str(overrides.get('disturbance', 'zero')))
    if any(k in overrides for k in _LOAD_KEYS):
        try:
            amplitude = float(overrides.get('disturbance_amplitude',  # type: ignore[arg-type]
                                            load.amplitude))
            omega = float(overrides.get('disturbance_omega', load.omega))  # type: ignore[arg-type]
        except (TypeError, ValueError):
            raise ModelError('disturbance_amplitude and disturbance_omega must be numbers') from None
        load = LoadTorque(amplitude=amplitude, omega=omega, phase=load.phase)
    return MotorJointsPlant(joints=joints, load=load)


# ----------------------------------------------------------------------------------------------
# Error dynamics of Sec. 3 and the model feedforward.
# ----------------------------------------------------------------------------------------------

def error_dynamics_coefficients(joint: MotorJointParams) -> tuple[float, float, float]:
    """(a1, a2, b1) of eq. (3) for x = [e, e'], e = q_d - q: a1 = 0, a2 = -B/J, b1 = -r K/J.

    Units: a1 in 1/s^2, a2 in 1/s, b1 in rad/(V s^2).
    """
    return 0.0, -joint.B_m / joint.J_m, -joint.r * joint.K_m / joint.J_m


def error_dynamics_matrices(joint: MotorJointParams) -> tuple[FloatArray, FloatArray, FloatArray]:
    """A (2, 2), B (2, 1) of eq. (3) and G (2, 1) with eta = G tau (tau in N m).

    G = [0, r^2 / J_m]^T (rad/(N m s^2)), the paper's eta of Sec. 3.
    """
    a1, a2, b1 = error_dynamics_coefficients(joint)
    A = np.array([[0.0, 1.0], [a1, a2]])
    B = np.array([[0.0], [b1]])
    G = np.array([[0.0], [joint.r ** 2 / joint.J_m]])
    return A, B, G


def disturbance_bound(joint: MotorJointParams, tau_bound: float) -> float:
    """m with ||eta(t)|| <= m for |tau(t)| <= tau_bound (N m): m = r^2 tau_bound / J_m (rad/s^2).

    This is the paper's eta of Sec. 3 (load torque only; the model is assumed exact).

    Raises:
        ModelError: tau_bound negative or not finite.
    """
    if not (np.isfinite(tau_bound) and tau_bound >= 0):
        raise ModelError(f'tau_bound must be a finite number >= 0, got {tau_bound!r}')
    return joint.r ** 2 * float(tau_bound) / joint.J_m


def _vector(name: str, value: ArrayLike, n: int) -> FloatArray:
    arr = np.asarray(value, dtype=np.float64)
    if arr.shape != (n,):
        raise ModelError(f'{name} must have shape ({n},), got {arr.shape}')
    return arr


def feedforward_voltage(
    joints: Sequence[MotorJointParams], q_d: ArrayLike, qd_d: ArrayLike, qdd_d: ArrayLike
) -> FloatArray:
    """Model feedforward u_pr = (J qdd_d + B qd_d) / (r K) per joint, shape (n,), V (Sec. 3).

    With v = u_pr, zero load torque and matching initial state, q(t) = q_d(t) exactly.
    ``q_d`` (rad) does not enter; it is checked for shape only.

    Args:
        joints: the n joint actuators.
        q_d: desired positions, shape (n,), rad.
        qd_d: desired velocities, shape (n,), rad/s.
        qdd_d: desired accelerations, shape (n,), rad/s^2.

    Raises:
        ModelError: a shape does not match the number of joints.
    """
    n = len(joints)
    _vector('q_d', q_d, n)
    qd = _vector('qd_d', qd_d, n)
    qdd = _vector('qdd_d', qdd_d, n)
    J = np.array([j.J_m for j in joints])
    B = np.array([j.B_m for j in joints])
    rK = np.array([j.r * j.K_m for j in joints])
    return np.asarray((J * qdd + B * qd) / rK, dtype=np.float64)
