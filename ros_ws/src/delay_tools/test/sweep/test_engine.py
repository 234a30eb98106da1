"""The sweep engine: rows scored by the analysis, fallbacks, boundary, resume."""

from __future__ import annotations

import json

import numpy as np
import pytest

from delay_tools.analysis.metrics import joint_metrics, stability_verdict
from delay_tools.errors import SweepError
from delay_tools.loop.scenario import default_scenario
from delay_tools.loop.simulator import simulate
from delay_tools.sweep.engine import read_points, run_chunk, run_sweep
from delay_tools.sweep.grid import parse_axis
from delay_tools.sweep.score import run_from_result

pytest.importorskip('pyarrow')


def test_rows_carry_the_analysis_scores_and_fallbacks_equal_simulate() -> None:
    base = default_scenario().replace(duration=1.0)
    scenarios = [base.replace(delay=0.02), base.replace(delay=0.15),
                 base.replace(channel={'kind': 'uniform', 'jitter': 0.01}, delay=0.05),
                 base.replace(model='motor_joints', controller='pd', controller_params={})]
    rows = run_chunk([(str(i), s.to_dict()) for i, s in enumerate(scenarios)])
    assert [r['engine'] for r in rows] == ['batch', 'batch', 'batch', 'single']
    assert rows[3]['fallback'] == 'model motor_joints is not batched'
    for scenario, row in zip(scenarios, rows):
        run = run_from_result(simulate(scenario))
        metrics = joint_metrics(run, effort_limit=list(scenario.effort_limit))
        verdict = stability_verdict(run)
        assert row['stable'] == (verdict['verdict'] == 'stable')
        for name, joint in metrics.items():
            assert abs(row[f'{name}.rms_error'] - joint['rms_error']) <= 1e-12
            assert abs(row[f'{name}.final_max_error'] -
                       verdict['checks'][name]['final_envelope']) <= 1e-12
        assert row['max_error'] == max(m['max_error'] for m in metrics.values())


def test_sweep_files_boundary_seeds_and_resume(tmp_path) -> None:
    base = default_scenario().replace(duration=2.0)
    axes = [parse_axis('delay=0.05:0.25:0.05'), parse_axis('wn=4,8')]
    out = tmp_path / 'sw'
    first = run_sweep(base, axes, out, seeds=2, workers=1, progress=False)
    assert first.summary['points'] == 10 and first.summary['rows'] == 20
    table = read_points(out / 'points.parquet')
    assert len(table) == 20 and len({r['key'] for r in table}) == 20
    assert {r['seed'] for r in table} == {0, 1}
    summary = json.loads((out / 'summary.json').read_text())
    by = {b['params']['wn']: b['max_stable_delay'] for b in summary['boundary']}
    # exact linear margins: 0.162 s (wn 4) and 0.081 s (wn 8); the grid step is 0.05 s
    assert by[4] == pytest.approx(0.15) and by[8] == pytest.approx(0.05)
    with pytest.raises(SweepError, match='--resume'):
        run_sweep(base, axes, out, workers=1, seeds=2, progress=False)
    again = run_sweep(base, axes, out, seeds=2, workers=1, resume=True, progress=False)
    assert again.resumed == 20 and again.steps == 0
    assert [r['key'] for r in again.rows] == [r['key'] for r in table]
    # an interrupted sweep: drop one part and resume; only its rows run again
    parts = sorted((out / 'parts').glob('*.parquet'))
    parts[0].unlink()
    third = run_sweep(base, axes, out, seeds=2, workers=1, resume=True, progress=False)
    assert 0 < third.steps and third.resumed < 20
    assert [np.float64(r['final_max_error']) for r in read_points(out / 'points.parquet')] == \
        [np.float64(r['final_max_error']) for r in table]
