"""One experiment's parameters, shared by the launcher, the nodes and the offline simulator."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import TYPE_CHECKING, Any, Mapping

from delay_plant.config_yaml import load_yaml_file
from delay_tools.errors import ScenarioError

if TYPE_CHECKING:
    from delay_plant.sensor import NoiseModel
    from delay_tools.loop.channel import ChannelModel


@dataclass(frozen=True)
class Scenario:
    """Everything that defines a run (SI units).

    Attributes:
        model: plant model name (``arm2dof``).
        model_params: overrides of the model's constants.
        rate_hz: control/measurement rate, Hz (1e9 / rate_hz must be whole ns).
        substeps: RK4 sub-steps per period.
        duration: simulated time, s (the plant publishes round(duration * rate_hz) + 1 ticks).
        initial_position: q(0), rad.
        initial_velocity: qd(0), rad/s.
        effort_limit: symmetric effort saturation per joint (N m for the arm).
        delay: measurement delay d of the relay, s.
        controller: control law name.
        controller_params: the law's parameters (gains etc.).
        channel: the relay's channel model beyond the constant ``delay`` (see
            :class:`delay_tools.loop.channel.ChannelModel`: kind, jitter, delay_min, delay_max,
            gamma_shape, dropout, drop_probability, p_good_to_bad, p_bad_to_good, loss_good,
            loss_bad, order, seed).
        noise: the plant's position noise (see :class:`delay_plant.sensor.NoiseModel`: kind none,
            chirp or white; amplitude rad; f0, f1 Hz; windows [[start, end], ...] s; seed).
        controller_model_params: the constants of the model the law is built on, when they differ
            from the plant's (model error); None = the plant's ``model_params``.
        gains_file: a gains file the law takes its gains from (checked against law, model,
            joints and the measurement delay).
        command_delay: constant delay of a second relay on the command path (input delay), s;
            0 = no command relay.
    """

    model: str = 'arm2dof'
    model_params: dict[str, Any] = field(default_factory=dict)
    rate_hz: float = 1000.0
    substeps: int = 1
    duration: float = 10.0
    initial_position: tuple[float, ...] = (0.0, 0.0)
    initial_velocity: tuple[float, ...] = (0.0, 0.0)
    effort_limit: tuple[float, ...] = (50.0, 50.0)
    delay: float = 0.1
    controller: str = 'computed_torque'
    controller_params: dict[str, Any] = field(default_factory=dict)
    channel: dict[str, Any] = field(default_factory=dict)
    command_delay: float = 0.0
    noise: dict[str, Any] = field(default_factory=dict)
    controller_model_params: dict[str, Any] | None = None
    gains_file: str | None = None

    def __post_init__(self) -> None:
        if not self.duration > 0:
            raise ScenarioError(f'duration must be > 0 s, got {self.duration!r}')
        if not self.delay >= 0:
            raise ScenarioError(f'delay must be >= 0 s, got {self.delay!r}')
        if not self.command_delay >= 0:
            raise ScenarioError(f'command_delay must be >= 0 s, got {self.command_delay!r}')
        if not self.rate_hz > 0:
            raise ScenarioError(f'rate_hz must be > 0, got {self.rate_hz!r}')

    def channel_model(self) -> ChannelModel:
        """The relay's channel model (``delay`` is the scenario's)."""
        from delay_tools.errors import RelayError
        from delay_tools.loop.channel import ChannelModel
        params = dict(self.channel)
        if 'delay' in params:
            raise ScenarioError("channel: set the delay with the scenario's 'delay' field")
        try:
            return ChannelModel(delay=self.delay, **params)
        except TypeError as exc:
            raise ScenarioError(f'channel: {exc}') from None
        except RelayError as exc:
            raise ScenarioError(f'channel: {exc}') from None

    def noise_model(self) -> NoiseModel:
        """The plant's sensor noise model."""
        from delay_plant.errors import ModelError
        from delay_plant.sensor import NoiseModel
        params = dict(self.noise)
        if 'windows' in params:
            params['windows'] = tuple(tuple(float(v) for v in w) for w in params['windows'])
        try:
            return NoiseModel(**params)
        except TypeError as exc:
            raise ScenarioError(f'noise: {exc}') from None
        except ModelError as exc:
            raise ScenarioError(f'noise: {exc}') from None

    @property
    def law_model_params(self) -> dict[str, Any]:
        """The model constants the controller's law uses."""
        if self.controller_model_params is None:
            return dict(self.model_params)
        return {**self.model_params, **self.controller_model_params}

    @property
    def ticks(self) -> int:
        """Number of control periods N (states are published at k = 0..N)."""
        return int(round(self.duration * self.rate_hz))

    @property
    def delay_ns(self) -> int:
        return int(round(self.delay * 1e9))

    def replace(self, **changes: Any) -> 'Scenario':
        """A copy with ``changes`` applied (unknown names raise :class:`ScenarioError`)."""
        known = {f.name for f in fields(self)}
        unknown = set(changes) - known
        if unknown:
            raise ScenarioError(f'unknown scenario field(s): {sorted(unknown)}')
        return Scenario(**{**asdict(self), **changes})

    def to_dict(self) -> dict[str, Any]:
        data = asdict(self)
        for key in ('initial_position', 'initial_velocity', 'effort_limit'):
            data[key] = list(data[key])
        return data

    @classmethod
    def from_dict(cls, data: dict[str, Any], *, source: str = 'scenario') -> 'Scenario':
        if not isinstance(data, dict):
            raise ScenarioError(f'{source}: expected a mapping, got {type(data).__name__}')
        known = {f.name for f in fields(cls)}
        unknown = set(data) - known
        if unknown:
            raise ScenarioError(f'{source}: unknown field(s) {sorted(unknown)}; known: {sorted(known)}')
        clean = dict(data)
        for key in ('initial_position', 'initial_velocity', 'effort_limit'):
            if key in clean:
                value = clean[key]
                if isinstance(value, (int, float)):
                    value = [value]
                try:
                    clean[key] = tuple(float(v) for v in value)
                except (TypeError, ValueError):
                    raise ScenarioError(f'{source}: {key} must be a list of numbers, got {value!r}') \
                        from None
        for key in ('rate_hz', 'duration', 'delay', 'command_delay'):
            if key in clean:
                try:
                    clean[key] = float(clean[key])
                except (TypeError, ValueError):
                    raise ScenarioError(f'{source}: {key} must be a number, got {clean[key]!r}') \
                        from None
        return cls(**clean)

    @classmethod
    def from_yaml(cls, path: str | Path) -> 'Scenario':
        path = Path(path)
        # bounded size, UTF-8, no YAML aliases, not a directory: one message, no traceback
        data = load_yaml_file(path, error=ScenarioError, what='scenario file')
        return cls.from_dict({} if data is None else data, source=str(path))


def default_scenario() -> Scenario:
    """The default experiment, from the package's ``config/default.yaml``."""
    from importlib.resources import files
    return Scenario.from_yaml(Path(str(files('delay_tools') / 'config' / 'default.yaml')))


def override_scenario(scenario: Scenario, *, duration: float | None = None,
                      delay: float | None = None, rate_hz: float | None = None,
                      controller: str | None = None, model: str | None = None,
                      gains_file: str | None = None, command_delay: float | None = None,
                      controller_params: Mapping[str, Any] | None = None,
                      channel: Mapping[str, Any] | None = None) -> Scenario:
    """``scenario`` with the values a user gave (on the command line) applied; None = keep.

    Args:
        duration: simulated time, s.
        delay: measurement delay d, s.
        rate_hz: control rate, Hz.
        controller: control law name. A different law drops the scenario's own
            ``controller_params`` (its gains belong to its law) and keeps only the given ones.
        model: plant model name.
        gains_file: gains file the law takes its gains from.
        command_delay: constant delay of the command relay, s.
        controller_params: law parameters that update the scenario's (e.g. ``kp`` per joint).
        channel: entries that update the scenario's ``channel`` mapping (keys as in
            :class:`delay_tools.loop.channel.ChannelModel`: ``kind``, ``jitter``, ...).

    Raises:
        ScenarioError: a value is bad, including the resulting channel model.
    """
    given = dict(controller_params or {})
    params = {**scenario.controller_params, **given}
    changes: dict[str, Any] = {'controller_params': params,
                               'channel': {**scenario.channel, **(channel or {})}}
    for name, value in (('duration', duration), ('delay', delay), ('rate_hz', rate_hz),
                        ('command_delay', command_delay), ('gains_file', gains_file),
                        ('model', model)):
        if value is not None:
            changes[name] = value
    if controller is not None and controller != scenario.controller:
        changes['controller'] = controller
        # the scenario's gains belong to its own law; keep only what was given here
        changes['controller_params'] = {k: v for k, v in params.items()
                                        if k not in scenario.controller_params}
    result = scenario.replace(**changes)
    result.channel_model()
    return result
