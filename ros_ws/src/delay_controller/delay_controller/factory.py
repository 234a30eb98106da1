"""Build a control law by name from plain parameters (shared by the node and the simulator)."""

from __future__ import annotations

from typing import Any, Callable, Mapping

from delay_plant.models import Arm2DofPlant, PlantModel

from .errors import LawError
from .laws import ComputedTorqueLaw, ControlLaw
from .reference import REFERENCES

#: Default gains of the computed-torque law: critically damped, wn = 4 rad/s (kp = wn^2,
#: kd = 2 wn); the linear delay margin of this loop is about 0.647 / wn = 0.16 s > 0.1 s.
COMPUTED_TORQUE_DEFAULTS: dict[str, Any] = {
    'kp': [16.0, 16.0], 'kd': [8.0, 8.0], 'reference': 'bahrami', 'reference_time': 'now',
}


def _reference(name: str) -> Callable:
    try:
        return REFERENCES[name]
    except KeyError:
        raise LawError(f'unknown reference {name!r}; known: {sorted(REFERENCES)}') from None


def _computed_torque(model: PlantModel, params: Mapping[str, Any]) -> ControlLaw:
    if not isinstance(model, Arm2DofPlant):
        raise LawError(f"controller 'computed_torque' needs the arm2dof model, got {model.name!r}")
    merged = {**COMPUTED_TORQUE_DEFAULTS, **params}
    unknown = set(merged) - set(COMPUTED_TORQUE_DEFAULTS)
    if unknown:
        raise LawError(f'unknown computed_torque parameter(s): {sorted(unknown)}')
    return ComputedTorqueLaw.create(
        model.params, kp=merged['kp'], kd=merged['kd'], reference=_reference(merged['reference']),
        reference_time=merged['reference_time'])


LAW_FACTORIES: dict[str, Callable[[PlantModel, Mapping[str, Any]], ControlLaw]] = {
    'computed_torque': _computed_torque,
}


def make_law(name: str, model: PlantModel, params: Mapping[str, Any] | None = None) -> ControlLaw:
    """The law ``name`` for ``model`` with ``params`` (unknown names raise :class:`LawError`)."""
    try:
        factory = LAW_FACTORIES[name]
    except KeyError:
        raise LawError(f'unknown controller {name!r}; known: {sorted(LAW_FACTORIES)}') from None
    return factory(model, dict(params or {}))
