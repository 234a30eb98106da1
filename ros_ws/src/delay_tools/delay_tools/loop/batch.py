"""Batched offline simulator: N scenarios stepped at once, numpy over the scenario axis.

It calls the very same formulas as the plant node, the controller node and
:func:`delay_tools.loop.simulator.simulate` - the arm's dynamics
(:func:`delay_plant.arm2dof.state_derivative_components`,
:func:`~delay_plant.arm2dof.inverse_dynamics_terms`), the RK4 stages
(:func:`delay_plant.integrator.rk4_components`) and the computed-torque PD
(:func:`delay_controller.laws.computed_torque.commanded_acceleration`) - with the math namespace
``numpy`` instead of ``math``, so each scenario's trajectory equals the single-scenario one (the
tests check 1e-12; on this machine it is bit for bit).

What is batched (:func:`unbatchable_reason` says why anything else is not): the ``arm2dof`` plant
with the ``computed_torque`` law (either ``reference_time``, any reference), every channel model
(constant, uniform or gamma delay, Bernoulli or Gilbert-Elliott dropout, either order policy),
sensor noise and a command relay; not a gains file. Within one batch, scenarios may differ in
delay, channel, noise, command delay, gains (``kp``/``kd``), initial state and effort limit;
scenarios that differ in anything else go to separate groups.

The measurement path does not depend on the state, so it is scheduled before the loop with the
relay's and the plant's own objects: per scenario a :class:`~delay_tools.loop.channel.Channel`
draws each sample's delay, a :class:`~delay_tools.loop.delay_line.DelayLine` (holding tick
indices) says which sample it releases at each tick, a :class:`~delay_plant.sensor.NoiseSource`
gives the noise, a second delay line the command relay's index. A constant delay without
dropout, noise or command relay needs no schedule (the released sample is ``k - ceil(d / T)``,
or the first one). The stepping keeps a ring buffer of the samples still to be released, so the
simulator's state is O(N x delay steps); the recorded signals are O(N x ticks).

A scenario whose effort becomes non-finite stops where :func:`simulate` raises
:class:`~delay_plant.errors.CommandError`: its ``diverged_at`` tick is set and its signals after
it are NaN.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np
from numpy.typing import NDArray

from delay_controller.laws.computed_torque import ComputedTorqueLaw, commanded_acceleration
from delay_controller.registry import make_law
from delay_plant import arm2dof
from delay_plant.integrator import rk4_components
from delay_plant.models import Arm2DofPlant, make_model
from delay_plant.plant import PlantStepper, ns_to_s
from delay_plant.sensor import NoiseSource
from delay_plant.timebase import ns_from_seconds
from delay_tools.loop.channel import Channel
from delay_tools.loop.delay_line import DelayLine
from delay_tools.loop.scenario import Scenario
from delay_tools.loop.simulator import SimulationResult

__all__ = ['BATCH_LAWS', 'BatchResult', 'batch_groups', 'simulate_batch', 'unbatchable_reason']

FloatArray = NDArray[np.float64]

#: The laws the batched simulator steps (the rest fall back to :func:`simulate`).
BATCH_LAWS = ('computed_torque',)
#: Scenario fields that may differ inside one batch.
_PER_SCENARIO = ('delay', 'channel', 'noise', 'command_delay', 'initial_position',
                 'initial_velocity', 'effort_limit')
_PER_SCENARIO_PARAMS = ('kp', 'kd')


def unbatchable_reason(scenario: Scenario) -> str | None:
    """Why ``scenario`` cannot run in the batched simulator, or None if it can."""
    if scenario.model != 'arm2dof':
        return f'model {scenario.model} is not batched'
    if scenario.controller not in BATCH_LAWS:
        return f'law {scenario.controller} is not batched'
    if scenario.gains_file:
        return 'a gains file is not batched'
    scenario.channel_model()
    scenario.noise_model()
    return None


def _simple(scenario: Scenario) -> bool:
    """A constant delay without dropout, noise or command relay: no schedule needed."""
    channel = scenario.channel_model()
    return (channel.kind == 'constant' and channel.dropout == 'none' and
            scenario.command_delay == 0 and scenario.noise_model().kind == 'none')


def _schedule(scenario: Scenario, rows: int, period: int, n: int
              ) -> tuple[NDArray[np.int64], FloatArray | None, NDArray[np.int64] | None]:
    """(released sample index per tick, noise (rows, n) or None, command relay index or None)
    of one scenario, from the relay's and the sensor's own objects (module docstring)."""
    channel_model = scenario.channel_model()
    channel = Channel(channel_model)
    line: DelayLine[int] = DelayLine(scenario.delay_ns, order=channel_model.order)
    noise = NoiseSource(scenario.noise_model(), n)
    noisy = noise.model.kind != 'none'
    released = np.zeros(rows, dtype=np.int64)
    values = np.zeros((rows, n)) if noisy else None
    for k in range(rows):
        t_ns = k * period
        if values is not None:
            values[k] = noise.sample(t_ns * 1e-9)
        delay_ns = channel.draw()
        if delay_ns is None:
            line.note_dropped(t_ns, k)
        else:
            line.push(t_ns, k, delay_ns)
        released[k] = line.release(t_ns)[1]
    commanded = None
    if scenario.command_delay > 0:
        command_line: DelayLine[int] = DelayLine(ns_from_seconds(scenario.command_delay))
        commanded = np.array([command_line.push_and_release(k * period, k)[1]
                              for k in range(rows)], dtype=np.int64)
    return released, values, commanded


def _group_key(scenario: Scenario) -> str:
    data = scenario.to_dict()
    for name in _PER_SCENARIO:
        data.pop(name)
    data['controller_params'] = {k: v for k, v in data['controller_params'].items()
                                 if k not in _PER_SCENARIO_PARAMS}
    return json.dumps(data, sort_keys=True, default=str)


def batch_groups(scenarios: Sequence[Scenario]) -> list[list[int]]:
    """Indices of ``scenarios`` (all batchable) grouped by what one batch must share."""
    groups: dict[str, list[int]] = {}
    for i, scenario in enumerate(scenarios):
        groups.setdefault(_group_key(scenario), []).append(i)
    return list(groups.values())


@dataclass(frozen=True)
class BatchResult:
    """The signals of N scenarios, time-major: (K, N, n) arrays, K = ticks + 1, n joints.

    ``position`` (as published: with the sensor noise), ``true_position`` (None: no scenario has
    noise, then it is ``position``), ``velocity``, ``applied_effort``, ``command``;
    ``delayed_index`` (K, N) the tick whose sample the relay released at each tick;
    ``reference_*`` (K, n) shared by the batch; ``diverged_at`` (N,) the tick at which the
    effort became non-finite, -1 if never.
    """

    joint_names: tuple[str, ...]
    stamp_ns: NDArray[np.int64]
    position: FloatArray
    velocity: FloatArray
    applied_effort: FloatArray
    command: FloatArray
    delayed_index: NDArray[np.int64]
    reference_position: FloatArray
    reference_velocity: FloatArray
    reference_acceleration: FloatArray
    diverged_at: NDArray[np.int64]
    true_position: FloatArray | None = None

    def __len__(self) -> int:
        return int(self.diverged_at.shape[0])

    def result(self, i: int) -> SimulationResult:
        """Scenario ``i`` as the single-scenario simulator's :class:`SimulationResult`.

        Raises:
            ValueError: scenario ``i`` diverged (the single-scenario simulator raises there).
        """
        if self.diverged_at[i] >= 0:
            raise ValueError(f'scenario {i} diverged at tick {int(self.diverged_at[i])}')
        position = np.ascontiguousarray(self.position[:, i])
        velocity = np.ascontiguousarray(self.velocity[:, i])
        index = self.delayed_index[:, i]
        return SimulationResult(
            joint_names=self.joint_names, stamp_ns=self.stamp_ns.copy(), position=position,
            true_position=position.copy() if self.true_position is None else
            np.ascontiguousarray(self.true_position[:, i]), velocity=velocity,
            applied_effort=np.ascontiguousarray(self.applied_effort[:, i]),
            delayed_stamp_ns=self.stamp_ns[index], delayed_position=position[index],
            delayed_velocity=velocity[index],
            command=np.ascontiguousarray(self.command[:, i]),
            reference_position=self.reference_position.copy(),
            reference_velocity=self.reference_velocity.copy(),
            reference_acceleration=self.reference_acceleration.copy())


def _law(scenario: Scenario) -> ComputedTorqueLaw:
    law_model = make_model(scenario.model, scenario.law_model_params)
    law = make_law(scenario.controller, law_model, dict(scenario.controller_params))
    assert isinstance(law, ComputedTorqueLaw)
    return law


def simulate_batch(scenarios: Sequence[Scenario], *, record: bool = True) -> BatchResult:
    """Run ``scenarios`` (one group of :func:`batch_groups`) as one batch.

    Args:
        scenarios: batchable scenarios sharing everything but delay, kp/kd, initial state and
            effort limit.
        record: keep every tick's signals (False: only the last tick's, for benchmarks).

    Raises:
        ValueError: a scenario is not batchable, or they do not share one group.
    """
    if not scenarios:
        raise ValueError('simulate_batch needs at least one scenario')
    for s in scenarios:
        reason = unbatchable_reason(s)
        if reason is not None:
            raise ValueError(f'scenario not batchable: {reason}')
    if len(batch_groups(scenarios)) != 1:
        raise ValueError('scenarios differ in more than delay, kp/kd, initial state and '
                         'effort limit: split them with batch_groups()')
    first = scenarios[0]
    model = make_model(first.model, first.model_params)
    assert isinstance(model, Arm2DofPlant)
    stepper = PlantStepper.create(model, rate_hz=first.rate_hz, substeps=first.substeps,
                                  effort_limit=first.effort_limit)
    laws = [_law(s) for s in scenarios]
    law = laws[0]
    n_sc = len(scenarios)
    n = stepper.n_joints
    kp = np.stack([lw.kp for lw in laws])
    kd = np.stack([lw.kd for lw in laws])
    limit = np.stack([PlantStepper.create(model, rate_hz=s.rate_hz,
                                          effort_limit=s.effort_limit).effort_limit
                      for s in scenarios])
    period = stepper.period_ns
    steps = first.ticks
    rows = steps + 1
    cols = np.arange(n_sc)
    simple = all(_simple(s) for s in scenarios)
    ticks = np.arange(rows, dtype=np.int64)
    noise: FloatArray | None = None
    commanded: NDArray[np.int64] | None = None
    if simple:
        lag = np.array([-(-s.delay_ns // period) for s in scenarios], dtype=np.int64)
        released = None
        ring = int(lag.max()) + 1
    else:
        plans = [_schedule(s, rows, period, n) for s in scenarios]
        released = np.stack([p[0] for p in plans], axis=1)            # (K, N)
        ring = int((ticks[:, None] - released).max()) + 1
        if any(p[1] is not None for p in plans):
            noise = np.stack([p[1] if p[1] is not None else np.zeros((rows, n))
                              for p in plans], axis=2)                 # (K, n, N)
        if any(p[2] is not None for p in plans):
            commanded = np.stack([p[2] if p[2] is not None else ticks for p in plans], axis=1)
    command_ring = 1 if commanded is None else int((ticks[:, None] - commanded).max()) + 1
    state = []
    for s in scenarios:
        x = np.concatenate((np.asarray(s.initial_position, dtype=np.float64),
                            np.asarray(s.initial_velocity, dtype=np.float64)))
        if x.shape != (2 * n,):
            raise ValueError(f'initial_position/initial_velocity must have {n} entries each')
        state.append(x)
    x0 = np.stack(state)
    q1, q2, w1, w2 = (np.ascontiguousarray(x0[:, c]) for c in range(4))
    stamps = ticks * period
    refs = [law.reference(ns_to_s(int(t))) for t in stamps]
    ref_q = np.array([r.position for r in refs])
    ref_w = np.array([r.velocity for r in refs])
    ref_a = np.array([r.acceleration for r in refs])
    keep = rows if record else 1
    # component-major while stepping (contiguous writes), (K, N, n) views at the end
    names = ['position', 'velocity', 'applied_effort', 'command'] + \
        (['true_position'] if noise is not None else [])
    rec = {name: np.full((n, keep, n_sc), np.nan) for name in names}
    delayed_index = np.zeros((keep, n_sc), dtype=np.int64)
    hist = np.zeros((2 * n, ring * n_sc))  # ring buffer of measured [q1, q2, w1, w2]
    chist = np.zeros((n, command_ring * n_sc))  # ring buffer of the commands (command relay)
    ap1 = np.zeros(n_sc)
    ap2 = np.zeros(n_sc)
    diverged = np.full(n_sc, -1, dtype=np.int64)
    plant_params = model.params
    law_params = law.params
    stamp_error = law.reference_time == 'stamp'
    h = ns_to_s(period) / stepper.substeps
    kp1, kp2 = (np.ascontiguousarray(kp[:, c]) for c in range(2))
    kd1, kd2 = (np.ascontiguousarray(kd[:, c]) for c in range(2))
    lim1, lim2 = (np.ascontiguousarray(limit[:, c]) for c in range(2))
    same_lag = simple and bool((lag == lag[0]).all())

    def derivative(t: float, x: list[Any], u: Any) -> list[Any]:
        return arm2dof.state_derivative_components(plant_params, x, u, xp=np)

    for k in range(rows):
        slot = k % ring
        m1, m2 = (q1, q2) if noise is None else (q1 + noise[k, 0], q2 + noise[k, 1])
        for c, comp in enumerate((m1, m2, w1, w2)):
            hist[c, slot * n_sc:(slot + 1) * n_sc] = comp
        j = np.maximum(k - lag, 0) if released is None else released[k]
        if same_lag:
            src = int(j[0]) % ring
            qd1, qd2, wd1, wd2 = (hist[c, src * n_sc:(src + 1) * n_sc] for c in range(4))
        else:
            flat = (j % ring) * n_sc + cols
            qd1, qd2, wd1, wd2 = (np.take(hist[c], flat) for c in range(4))
        if stamp_error:
            r1q, r2q, r1w, r2w = ref_q[j, 0], ref_q[j, 1], ref_w[j, 0], ref_w[j, 1]
        else:
            r1q, r2q, r1w, r2w = ref_q[k, 0], ref_q[k, 1], ref_w[k, 0], ref_w[k, 1]
        a1 = commanded_acceleration(ref_a[k, 0], r1q, r1w, qd1, wd1, kp1, kd1)
        a2 = commanded_acceleration(ref_a[k, 1], r2q, r2w, qd2, wd2, kp2, kd2)
        u1, u2 = arm2dof.inverse_dynamics_terms(law_params, qd1, qd2, wd1, wd2, a1, a2, xp=np)
        r = k if record else 0
        for arr, a_, b_ in ((rec['position'], m1, m2), (rec['velocity'], w1, w2),
                            (rec['applied_effort'], ap1, ap2), (rec['command'], u1, u2)):
            arr[0, r] = a_
            arr[1, r] = b_
        if noise is not None:
            rec['true_position'][0, r] = q1
            rec['true_position'][1, r] = q2
        delayed_index[r] = j
        if k < steps:
            e1, e2 = u1, u2
            if commanded is not None:
                cslot = k % command_ring
                chist[0, cslot * n_sc:(cslot + 1) * n_sc] = u1
                chist[1, cslot * n_sc:(cslot + 1) * n_sc] = u2
                cflat = (commanded[k] % command_ring) * n_sc + cols
                e1, e2 = np.take(chist[0], cflat), np.take(chist[1], cflat)
            if not np.isfinite(e1 + e2).all():
                bad = ~(np.isfinite(e1) & np.isfinite(e2)) & (diverged < 0)
                diverged[bad] = k
            ap1 = np.minimum(np.maximum(e1, -lim1), lim1)
            ap2 = np.minimum(np.maximum(e2, -lim2), lim2)
            q1, q2, w1, w2 = rk4_components(derivative, ns_to_s(k * period), [q1, q2, w1, w2],
                                            (ap1, ap2), h, stepper.substeps)
    out = {name: arr.transpose(1, 2, 0) for name, arr in rec.items()}
    for i in np.flatnonzero(diverged >= 0):
        for name in out:
            out[name][diverged[i] + 1:, i] = np.nan
    return BatchResult(joint_names=tuple(model.joint_names), stamp_ns=stamps if record else
                       stamps[-1:], delayed_index=delayed_index, reference_position=ref_q,
                       reference_velocity=ref_w, reference_acceleration=ref_a,
                       diverged_at=diverged, **out)
