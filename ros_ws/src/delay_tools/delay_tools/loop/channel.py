"""Channel models of the relay: how long each sample is held, and whether it arrives at all.

Every random draw comes from one seeded numpy Generator (PCG64), one draw set per sample in
arrival order, so a lockstep run is deterministic for a given seed. Kinds of delay:

* ``constant``: d(s) = ``delay``.
* ``uniform``: d ~ U[delay - jitter, delay + jitter], clipped to [delay_min, delay_max].
* ``gamma``: d = delay_min + G where G ~ Gamma(shape, scale) with mean ``delay - delay_min``,
  clipped to [delay_min, delay_max] (a heavy right tail, like a congested link).

Dropout: ``none``; ``bernoulli`` (each sample lost with probability ``drop_probability``);
``gilbert_elliott`` (two-state Markov chain, good -> bad with ``p_good_to_bad``, bad -> good with
``p_bad_to_good``, loss probability ``loss_good`` / ``loss_bad`` in each state: bursty losses).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from delay_tools.errors import RelayError

DELAY_KINDS = ('constant', 'uniform', 'gamma')
DROPOUT_KINDS = ('none', 'bernoulli', 'gilbert_elliott')
ORDER_POLICIES = ('stamp', 'overtake')


@dataclass(frozen=True)
class ChannelModel:
    """Parameters of a channel (delays in s, probabilities in [0, 1])."""

    kind: str = 'constant'
    delay: float = 0.1
    jitter: float = 0.0
    delay_min: float = 0.0
    delay_max: float = float('inf')
    gamma_shape: float = 2.0
    dropout: str = 'none'
    drop_probability: float = 0.0
    p_good_to_bad: float = 0.0
    p_bad_to_good: float = 1.0
    loss_good: float = 0.0
    loss_bad: float = 1.0
    order: str = 'stamp'
    seed: int = 0

    def __post_init__(self) -> None:
        if self.kind not in DELAY_KINDS:
            raise RelayError(f'channel kind must be one of {DELAY_KINDS}, got {self.kind!r}')
        if self.dropout not in DROPOUT_KINDS:
            raise RelayError(f'dropout must be one of {DROPOUT_KINDS}, got {self.dropout!r}')
        if self.order not in ORDER_POLICIES:
            raise RelayError(f'order must be one of {ORDER_POLICIES}, got {self.order!r}')
        for name in ('delay', 'jitter', 'delay_min'):
            value = getattr(self, name)
            if not (np.isfinite(value) and value >= 0):
                raise RelayError(f'channel parameter {name} must be finite and >= 0 s, '
                                 f'got {value!r}')
        if not self.delay_max >= self.delay_min:
            raise RelayError(f'delay_max ({self.delay_max}) must be >= delay_min '
                             f'({self.delay_min})')
        if self.kind == 'gamma':
            if not self.gamma_shape > 0:
                raise RelayError(f'gamma_shape must be > 0, got {self.gamma_shape!r}')
            if not self.delay > self.delay_min:
                raise RelayError(f'gamma channel: delay (the mean, {self.delay}) must exceed '
                                 f'delay_min ({self.delay_min})')
        for name in ('drop_probability', 'p_good_to_bad', 'p_bad_to_good', 'loss_good',
                     'loss_bad'):
            value = getattr(self, name)
            if not 0.0 <= value <= 1.0:
                raise RelayError(f'channel parameter {name} must be in [0, 1], got {value!r}')
        if not isinstance(self.seed, int) or self.seed < 0:
            raise RelayError(f'seed must be an integer >= 0, got {self.seed!r}')

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready description (what the bag manifest records)."""
        data = asdict(self)
        if not np.isfinite(data['delay_max']):
            data['delay_max'] = None
        return data

    @property
    def bounds(self) -> tuple[float, float]:
        """[d_min, d_max] that every released delay respects, s."""
        if self.kind == 'constant':
            return self.delay, self.delay
        return self.delay_min, self.delay_max


class Channel:
    """The stateful, seeded realisation of a :class:`ChannelModel`."""

    def __init__(self, model: ChannelModel) -> None:
        self.model = model
        self._rng = np.random.Generator(np.random.PCG64(model.seed))
        self._bad = False
        self.drawn = 0
        self.dropped = 0

    def draw(self) -> int | None:
        """Delay of the next sample in ns, or None if the channel loses it."""
        m = self.model
        self.drawn += 1
        # Always consume the same number of draws per sample, so one choice (e.g. dropout)
        # does not shift the delay sequence of another.
        u_drop, u_state, u_delay = self._rng.random(3)
        lost = False
        if m.dropout == 'bernoulli':
            lost = u_drop < m.drop_probability
        elif m.dropout == 'gilbert_elliott':
            self._bad = (u_state >= m.p_bad_to_good) if self._bad else (u_state < m.p_good_to_bad)
            lost = u_drop < (m.loss_bad if self._bad else m.loss_good)
        if m.kind == 'constant':
            delay = m.delay
        elif m.kind == 'uniform':
            delay = m.delay - m.jitter + 2.0 * m.jitter * u_delay
        else:
            scale = (m.delay - m.delay_min) / m.gamma_shape
            delay = m.delay_min + float(self._rng.gamma(m.gamma_shape, scale))
        if m.kind != 'constant':
            delay = min(max(delay, m.delay_min), m.delay_max)
        if lost:
            self.dropped += 1
            return None
        return int(round(delay * 1e9))

