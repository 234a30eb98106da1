"""``python -m delay_tools.bench.lmi``: time of one SDP solve and of the whole max-delay
bisection, per model variant (planar, 3-D) and solver (Clarabel, SCS), medians of repeats.

``--formulations paper,jensen`` adds the corrected LMI (``jensen_lmi``, variant ``polytopeN``:
N samples of A0(t); one solve at d = 0.15 s, the bisection to 1 ms).

A benchmark, not a test: targets (issue 3) planar bisection <= 5 s, 3-D <= 60 s.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from typing import Sequence

from delay_tools.lmi.bahrami import REPAIRED, max_delay, synthesize
from delay_tools.lmi.jensen import JensenLmi, bahrami_vertices
from delay_tools.lmi.jensen import max_delay as jensen_max_delay

#: The repaired parameter set whose d_max is pinned in the tests.


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog='python -m delay_tools.bench.lmi')
    parser.add_argument('--repeats', type=int, default=3)
    parser.add_argument('--solvers', default='CLARABEL,SCS')
    parser.add_argument('--variants', default='planar,3d')
    parser.add_argument('--formulations', default='paper',
                        help='comma-separated: paper (LMIs (9)-(13), repaired set), jensen')
    parser.add_argument('--samples', type=int, default=12, help='jensen: samples of A0(t)')
    parser.add_argument('--d-lo', type=float, default=1e-4,
                        help='paper: lower end of the bisection, s (default 1e-4; SCS does not '
                        'reach a certified point at 1e-4 s, use e.g. 0.05)')
    parser.add_argument('--json', action='store_true')
    args = parser.parse_args(argv)
    rows = []
    formulations = args.formulations.split(',')
    for solver in args.solvers.split(','):
        if 'jensen' in formulations:
            rows.append(_jensen_row(solver, args.samples, args.repeats))
        if 'paper' not in formulations:
            continue
        for variant in args.variants.split(','):
            solve, bisect, d_max = [], [], None
            for _ in range(args.repeats):
                t0 = time.perf_counter()
                synthesize(0.43, variant, **REPAIRED, solver=solver)
                solve.append(time.perf_counter() - t0)
                t0 = time.perf_counter()
                result = max_delay(variant, **REPAIRED, solver=solver, d_lo=args.d_lo)
                bisect.append(time.perf_counter() - t0)
                d_max = result.d_max
            rows.append({'solver': solver, 'variant': variant, 'd_max': d_max, 'd_lo': args.d_lo,
                         'solve_seconds_median': statistics.median(solve),
                         'bisection_seconds_median': statistics.median(bisect),
                         'solves_per_bisection': result.solves})
            print(f'lmi_bench: {solver} {variant}: one solve {rows[-1]["solve_seconds_median"]:.2f}'
                  f' s, bisection {rows[-1]["bisection_seconds_median"]:.2f} s '
                  f'({result.solves} solves), d_max {d_max}', file=sys.stderr)
    if args.json:
        print(json.dumps({'rows': rows}, sort_keys=True))
    else:
        print(f"{'solver':<10}{'variant':<8}{'one solve [s]':>15}{'bisection [s]':>15}"
              f"{'solves':>8}{'d_max [s]':>11}")
        for r in rows:
            print(f"{r['solver']:<10}{r['variant']:<8}{r['solve_seconds_median']:>15.2f}"
                  f"{r['bisection_seconds_median']:>15.2f}{r['solves_per_bisection']:>8}"
                  f"{(r['d_max'] or float('nan')):>11.4f}")
    return 0


def _jensen_row(solver: str, samples: int, repeats: int) -> dict:
    solve, bisect, d_max, solves = [], [], None, 0
    for _ in range(repeats):
        t0 = time.perf_counter()
        lmi = JensenLmi(bahrami_vertices(samples), solver=solver)
        lmi.solve(0.15)
        solve.append(time.perf_counter() - t0)          # includes building the problem
        t0 = time.perf_counter()
        result = jensen_max_delay(lmi, tol=1e-3)
        bisect.append(time.perf_counter() - t0)
        d_max, solves = result.d_max, result.solves
    row = {'solver': solver, 'variant': f'polytope{samples}', 'formulation': 'jensen',
           'd_max': d_max, 'solve_seconds_median': statistics.median(solve),
           'bisection_seconds_median': statistics.median(bisect), 'solves_per_bisection': solves}
    print(f'lmi_bench: {solver} jensen polytope{samples}: build + one solve '
          f'{row["solve_seconds_median"]:.2f} s, bisection {row["bisection_seconds_median"]:.2f} s'
          f' ({solves} solves), d_max {d_max}', file=sys.stderr)
    return row


if __name__ == '__main__':
    sys.exit(main())
