"""The plant's step function, shared by the plant node and the offline simulator."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .errors import CommandError, ModelError
from .integrator import rk4_step
from .models import PlantModel
from .timebase import period_ns_from_rate, seconds_from_ns

FloatArray = NDArray[np.float64]


#: Integer ns -> float s; kept under this name for its importers (see :mod:`.timebase`).
ns_to_s = seconds_from_ns

__all__ = ['FloatArray', 'PlantStepper', 'ns_to_s', 'period_ns_from_rate']


@dataclass(frozen=True)
class PlantStepper:
    """Integrates a model over one control period with the effort held (zero-order hold).

    Attributes:
        model: the plant model.
        period_ns: control period, ns.
        substeps: RK4 sub-steps per period.
        effort_limit: symmetric saturation per joint, shape (n,), in the input's unit.
    """

    model: PlantModel
    period_ns: int
    substeps: int
    effort_limit: FloatArray

    @classmethod
    def create(
        cls, model: PlantModel, *, rate_hz: float, substeps: int = 1,
        effort_limit: ArrayLike = np.inf,
    ) -> 'PlantStepper':
        """Validate the arguments and build a stepper (``effort_limit`` scalar or per joint)."""
        n = len(model.joint_names)
        limit = np.broadcast_to(np.asarray(effort_limit, dtype=np.float64), (n,)).copy()
        if np.any(~(limit > 0)):
            raise ModelError(f'effort_limit must be > 0 for every joint, got {limit.tolist()}')
        if int(substeps) < 1:
            raise ModelError(f'substeps must be >= 1, got {substeps!r}')
        return cls(model, period_ns_from_rate(rate_hz), int(substeps), limit)

    @property
    def limits(self) -> tuple[float, ...]:
        """The effort limits as floats (cached: this is on the loop's hot path)."""
        cached = self.__dict__.get('_limits')
        if cached is None:
            cached = tuple(float(v) for v in self.effort_limit)
            object.__setattr__(self, '_limits', cached)
        return cached

    @property
    def n_joints(self) -> int:
        return len(self.model.joint_names)

    def saturate(self, effort: ArrayLike) -> FloatArray:
        """Clip a commanded effort to the limits; rejects wrong shapes and non-finite values."""
        try:
            values = effort.tolist() if isinstance(effort, np.ndarray) and effort.ndim == 1 \
                and effort.dtype == np.float64 else \
                [float(v) for v in effort]  # type: ignore[union-attr, arg-type]
        except TypeError:
            raise CommandError(f'effort must be a sequence of {self.n_joints} numbers, '
                               f'got {effort!r}') from None
        if len(values) != self.n_joints:
            raise CommandError(f'effort must have {self.n_joints} entries, got {len(values)}')
        if not all(math.isfinite(v) for v in values):
            raise CommandError(f'effort must be finite, got {values}')
        return np.array([min(max(v, -lim), lim) for v, lim in zip(values, self.limits)])

    def step(self, t_ns: int, state: FloatArray, applied_effort: FloatArray) -> FloatArray:
        """State at ``t_ns + period_ns`` from ``state`` at ``t_ns`` with the (saturated) effort held."""
        return rk4_step(self.model.derivative, seconds_from_ns(t_ns), state, applied_effort,
                        seconds_from_ns(self.period_ns), substeps=self.substeps,
                        scalar=bool(getattr(self.model, 'scalar_state', False)))
