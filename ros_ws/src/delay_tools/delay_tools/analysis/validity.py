"""Whether a recorded run can be judged at all: malformed samples, and runs cut short.

The stability verdict (:func:`delay_tools.analysis.metrics.stability_verdict`) says ``stable`` or
``unstable`` about the samples it is given; this module says when that would mislead, with the
third verdict values:

* **invalid**: the bag holds samples the loop cannot have produced, so its signals cannot be
  scored: a JointState loop topic whose joint names repeat a joint (which value is whose?); a
  message whose position, velocity or effort array has neither n entries nor none; a sample
  stamped outside the run (farther than :data:`OUTSIDE_FACTOR` x the run's tick count x its
  median period from the topic's median stamp: a forged or corrupt stamp). The malformed samples
  are left out of every metric (:func:`delay_tools.analysis.align.align`), and counted here.
* **incomplete**: a run the project's recorder wrote (its manifest says so) that did not end
  as recorded runs end: no count check in the bag (the recorder was killed, or the bag was
  recovered), a failed count check, the plant not reporting ``finished``, or fewer ticks than
  the manifest's scenario has (``duration x rate_hz + 1``).

Bags without this project's manifest (another recorder, a hand-made bag) are judged on their
samples alone: only ``invalid`` applies to them.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from delay_tools.bags.signals import parse_json_value

if TYPE_CHECKING:
    from delay_tools.analysis.align import Run
    from delay_tools.bags.signals import RunSignals

__all__ = ['OUTSIDE_FACTOR', 'VALIDITY_RULE', 'recorded_by_recorder', 'run_validity']

#: A stamp farther than this many run lengths from the topic's median stamp is outside the run.
OUTSIDE_FACTOR = 1.0

VALIDITY_RULE = (
    'invalid if a loop topic has duplicate joint names, wrong-length arrays or samples stamped '
    'outside the run (those samples are left out); incomplete if the recorder wrote the bag but '
    'its count check is missing or failed, the plant did not report finished, or fewer ticks '
    'than the manifest scenario were recorded')


def recorded_by_recorder(manifest: dict[str, Any]) -> bool:
    """Whether the manifest is the one the project's recorder writes (it adds these keys)."""
    return 'recorded_by' in manifest or 'ros_domain_id' in manifest


def _expected_ticks(manifest: dict[str, Any]) -> int | None:
    scenario = manifest.get('scenario')
    if not isinstance(scenario, dict):
        return None
    try:
        duration, rate = float(scenario['duration']), float(scenario['rate_hz'])
    except (KeyError, TypeError, ValueError):
        return None
    if not (duration >= 0 and rate > 0) or duration * rate > 1e12:
        return None
    return int(round(duration * rate)) + 1


def run_validity(signals: RunSignals, run: Run) -> dict[str, Any]:
    """Judge whether the run can be judged (module rules).

    Returns:
        ``verdict`` (``invalid``, ``incomplete`` or ``None`` = judge it), ``reason`` (the
        problems, one sentence each, joined with ``; ``), ``problems`` (the list), ``rejected``
        (topic -> reason -> samples left out of the analysis) and ``rule``.
    """
    invalid: list[str] = []
    incomplete: list[str] = []
    for topic, why in sorted(run.duplicate_names.items()):
        invalid.append(f'{topic} has duplicate joint names {list(why)}: its values cannot be '
                       'assigned to joints')
    for topic, reasons in sorted(run.rejected.items()):
        for reason, count in sorted(reasons.items()):
            if count:
                invalid.append(f'{count} {topic} sample(s) with {reason} left out')
    manifest = signals.manifest()
    if recorded_by_recorder(manifest):
        check = signals.metadata.get('delay_loop_check')
        if not check:
            incomplete.append('the bag has no count check: the recorder did not close it '
                              '(killed, or the bag was recovered)')
        elif parse_json_value(check.get('ok')) is not True:
            problems = parse_json_value(check.get('problems'))
            detail = '; '.join(map(str, problems)) if isinstance(problems, list) and problems \
                else 'no detail'
            incomplete.append(f'the recorder\'s count check failed ({detail})')
        status = signals.plant_diagnostics.get('message')
        if status != 'finished':
            incomplete.append(f'the plant did not report finished (last status: '
                              f'{status if status is not None else "none recorded"})')
        expected = _expected_ticks(manifest)
        got = len(run.stamp_ns)
        if expected is not None and got < expected:
            incomplete.append(f'{got} of the scenario\'s {expected} ticks recorded on '
                              '/joint_states')
    problems = invalid + incomplete
    verdict = 'invalid' if invalid else 'incomplete' if incomplete else None
    return {'verdict': verdict, 'reason': '; '.join(problems), 'problems': problems,
            'rejected': {t: dict(r) for t, r in run.rejected.items()}, 'rule': VALIDITY_RULE}
