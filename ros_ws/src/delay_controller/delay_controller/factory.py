"""Build a control law by name from plain parameters (shared by the node and the simulator)."""

from __future__ import annotations

from typing import Any, Callable, Mapping

import numpy as np

from delay_plant.models import Arm2DofPlant, PlantModel
from delay_plant.motor_joints import PUMA_DELAY, PUMA_GAINS, MotorJointsPlant
from delay_plant.plant import period_ns_from_rate

from .errors import LawError
from .joint_laws import DelayBasedLaw, PDLaw
from .laws import ComputedTorqueLaw, ControlLaw
from .nonminimal_law import (JOINT_FEEDFORWARD_DEFAULTS, NONMINIMAL_DEFAULTS, PREDICTOR_DEFAULTS,
                             make_joint_feedforward_law, make_nonminimal_law, make_predictor_law)
from .reference import REFERENCES, trapezoid_reference

#: Default gains of the computed-torque law: critically damped, wn = 4 rad/s (kp = wn^2,
#: kd = 2 wn); the linear delay margin of this loop is about 0.647 / wn = 0.16 s > 0.1 s.
COMPUTED_TORQUE_DEFAULTS: dict[str, Any] = {
    'kp': [16.0, 16.0], 'kd': [8.0, 8.0], 'reference': 'bahrami', 'reference_time': 'now',
}

#: The default q_d of the joint laws: rest-to-rest trapezoid 0 -> 1 rad from t = 1 s,
#: 0.5 rad/s cruise, 0.5 rad/s^2 (accelerate 1 s, cruise 1 s, decelerate 1 s).
TRAPEZOID_DEFAULTS: dict[str, Any] = {
    'reference': 'trapezoid', 'trajectory_start': [0.0, 0.0], 'trajectory_goal': [1.0, 1.0],
    'trajectory_v_max': [0.5, 0.5], 'trajectory_a_max': [0.5, 0.5], 'trajectory_t_start': 1.0,
}
#: Gomez, Sec. 3: (k1, k2) = (3, 2) for joint 1 and (215, 53) for joint 2, h = 0.1 s; the PD of
#: the comparison uses kp = k1, kd = k2.
DELAY_BASED_DEFAULTS: dict[str, Any] = {
    'k1': [float(g[0]) for g in PUMA_GAINS], 'k2': [float(g[1]) for g in PUMA_GAINS],
    'h': float(PUMA_DELAY), 'rate_hz': 1000.0, **TRAPEZOID_DEFAULTS,
}
PD_DEFAULTS: dict[str, Any] = {
    'kp': [float(g[0]) for g in PUMA_GAINS], 'kd': [float(g[1]) for g in PUMA_GAINS],
    **TRAPEZOID_DEFAULTS,
}


def _merge(name: str, defaults: Mapping[str, Any], params: Mapping[str, Any]) -> dict[str, Any]:
    unknown = set(params) - set(defaults)
    if unknown:
        raise LawError(f'unknown {name} parameter(s): {sorted(unknown)}; known: {sorted(defaults)}')
    return {**defaults, **params}


def _reference(name: str, params: Mapping[str, Any]) -> Callable:
    if name == 'trapezoid':
        return trapezoid_reference(
            start=params['trajectory_start'], goal=params['trajectory_goal'],
            v_max=params['trajectory_v_max'], a_max=params['trajectory_a_max'],
            t_start=float(params['trajectory_t_start']))
    try:
        return REFERENCES[name]
    except KeyError:
        raise LawError(f"unknown reference {name!r}; known: {sorted(REFERENCES) + ['trapezoid']}") \
            from None


def _gains(value: Any, n: int, name: str) -> np.ndarray:
    arr = np.asarray(value, dtype=np.float64)
    if arr.ndim == 0:
        arr = np.full(n, float(arr))
    if arr.shape != (n,) or not np.all(np.isfinite(arr)):
        raise LawError(f'{name} must be a finite scalar or have {n} entries, got {value!r}')
    return arr


def _computed_torque(model: PlantModel, params: Mapping[str, Any]) -> ControlLaw:
    if not isinstance(model, Arm2DofPlant):
        raise LawError(f"controller 'computed_torque' needs the arm2dof model, got {model.name!r}")
    merged = _merge('computed_torque', COMPUTED_TORQUE_DEFAULTS, params)
    return ComputedTorqueLaw.create(
        model.params, kp=merged['kp'], kd=merged['kd'],
        reference=_reference(merged['reference'], merged),
        reference_time=merged['reference_time'])


def _joints(model: PlantModel, law: str) -> tuple:
    if not isinstance(model, MotorJointsPlant):
        raise LawError(f"controller {law!r} needs the motor_joints model, got {model.name!r}")
    return tuple(model.joints)


def _delay_based(model: PlantModel, params: Mapping[str, Any]) -> ControlLaw:
    joints = _joints(model, 'delay_based')
    merged = _merge('delay_based', DELAY_BASED_DEFAULTS, params)
    n = len(joints)
    period_ns = period_ns_from_rate(float(merged['rate_hz']))
    h = float(merged['h'])
    return DelayBasedLaw(joints, _gains(merged['k1'], n, 'k1'), _gains(merged['k2'], n, 'k2'),
                         int(round(h * 1e9)), period_ns,
                         _reference(merged['reference'], merged))


def _pd(model: PlantModel, params: Mapping[str, Any]) -> ControlLaw:
    joints = _joints(model, 'pd')
    merged = _merge('pd', PD_DEFAULTS, params)
    n = len(joints)
    return PDLaw(joints, _gains(merged['kp'], n, 'kp'), _gains(merged['kd'], n, 'kd'),
                 _reference(merged['reference'], merged))


LAW_FACTORIES: dict[str, Callable[[PlantModel, Mapping[str, Any]], ControlLaw]] = {
    'computed_torque': _computed_torque,
    'delay_based': _delay_based,
    'pd': _pd,
    'lmi_nonminimal': make_nonminimal_law,
    'predictor': make_predictor_law,
    'joint_feedforward': make_joint_feedforward_law,
}

#: Every parameter name any law accepts (the controller node declares these).
LAW_PARAMETERS = sorted(set(COMPUTED_TORQUE_DEFAULTS) | set(DELAY_BASED_DEFAULTS) |
                        set(PD_DEFAULTS) | set(NONMINIMAL_DEFAULTS) | set(PREDICTOR_DEFAULTS) |
                        set(JOINT_FEEDFORWARD_DEFAULTS))


def law_defaults(name: str) -> dict[str, Any]:
    """The default parameters of law ``name``."""
    return dict({'computed_torque': COMPUTED_TORQUE_DEFAULTS, 'delay_based': DELAY_BASED_DEFAULTS,
                 'pd': PD_DEFAULTS, 'lmi_nonminimal': NONMINIMAL_DEFAULTS,
                 'predictor': PREDICTOR_DEFAULTS,
                 'joint_feedforward': JOINT_FEEDFORWARD_DEFAULTS}[name])


def make_law(name: str, model: PlantModel, params: Mapping[str, Any] | None = None) -> ControlLaw:
    """The law ``name`` for ``model`` with ``params`` (unknown names raise :class:`LawError`)."""
    try:
        factory = LAW_FACTORIES[name]
    except KeyError:
        raise LawError(f'unknown controller {name!r}; known: {sorted(LAW_FACTORIES)}') from None
    return factory(model, dict(params or {}))


def params_with_gains(path: str, law: str, model: str, joint_names: Any,
                      explicit: Mapping[str, Any], *, expected_delay: float | None = None
                      ) -> tuple[dict[str, Any], Any]:
    """``explicit`` law parameters completed from a gains file (its matrices become per-joint
    vectors, its scalars numbers, for the names law ``law`` takes).

    Raises:
        GainsFileError: the file does not fit (law, model, joints, measurement delay).
        LawError: a parameter is both set and in the file, or the file holds none of the law's.
    """
    from .errors import GainsFileError
    from .gains import read_gains
    gains = read_gains(path, law=law, model=model, joint_names=list(joint_names))
    if expected_delay is not None and gains.measurement_delay is not None and \
            abs(gains.measurement_delay - expected_delay) > 1e-9:
        raise GainsFileError(f'{path}: measurement_delay: file has {gains.measurement_delay}, '
                             f'this run has {expected_delay}')
    accepted = law_defaults(law)
    merged = dict(explicit)
    taken = []
    for name, value in list(gains.matrices.items()) + list(gains.scalars.items()):
        if name in accepted:
            if name in explicit:
                raise LawError(f'{name} is set and also in gains file {path}: set one of them')
            merged[name] = np.asarray(value).tolist()
            taken.append(name)
    if not taken:
        raise LawError(f'gains file {path} holds no parameter of {law!r} '
                       f'(it takes {sorted(accepted)})')
    return merged, gains
