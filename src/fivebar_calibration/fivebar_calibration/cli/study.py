"""``study``: Monte Carlo study of the paper's simulation conditions (Table I / II analogue).

    study [--trials N] [--seed S] [--cases 0.01 0.01+dL ...] [--modes displacement absolute]
          [--methods iterative nlr] [--params home home+lengths] [--json]

Cases are named by the noise sigma in mm, ``+dL`` adding the paper's length errors:
0, 0.01, 0.001, 0+dL, 0.01+dL, 0.001+dL (all by default). For every case, measurement model,
method and free set it prints the mean estimate, the RMSE against the truth, the Cramer-Rao bound
from the same Jacobian, RMSE / CRB and the coverage of the 95 % intervals (angles in rad, lengths
in mm). The default 30 trials run in well under a minute; the benchmarks use many more.
Exit status 0, or 2 for bad flags (one line on stderr).
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from typing import NoReturn

from fivebar_calibration.cli.args import split_args
from fivebar_calibration.identification import param_sets, study

PROG = 'study'


class UsageError(Exception):
    pass


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:
        raise UsageError(message)


def _parser() -> argparse.ArgumentParser:
    p = _Parser(prog=PROG, description='Monte Carlo study of the five-bar identification under '
                                       "the paper's simulation conditions.")
    p.add_argument('--trials', type=int, default=30, help='seeded trials per case (default 30)')
    p.add_argument('--seed', type=int, default=0, help='random seed (default 0)')
    p.add_argument('--cases', nargs='+', choices=tuple(study.CASES), default=list(study.CASES),
                   metavar='CASE', help=f'cases: {", ".join(study.CASES)} (default: all)')
    p.add_argument('--modes', nargs='+', choices=study.MODES, default=list(study.MODES),
                   metavar='MODE', help='displacement and/or absolute (default: both)')
    p.add_argument('--methods', nargs='+', choices=study.METHODS, default=list(study.METHODS),
                   metavar='METHOD', help='iterative and/or nlr (default: both)')
    p.add_argument('--params', nargs='+', choices=param_sets.NAMES, default=['home'],
                   metavar='SET', help='free sets of the regression: '
                                       f'{", ".join(param_sets.NAMES)} (default: home, as the '
                                       "paper's tables)")
    p.add_argument('--json', action='store_true', help='print one JSON object (SI units)')
    return p


def _value(name: str, v: float | None, digits: int = 6) -> str:
    if v is None or v != v:
        return '-'
    return f'{v * param_sets.PARAMETERS[name].scale:.{digits}f}'


def _small(name: str, v: float | None) -> str:
    if v is None or v != v:
        return '-'
    return f'{v * param_sets.PARAMETERS[name].scale:.3g}'


def table(res: study.StudyResult) -> str:
    head = (f'{"case (sigma mm)":16s} {"model":12s} {"method":9s} {"set":12s} {"param":7s} '
            f'{"true":>10s} {"mean":>10s} {"RMSE":>9s} {"CRB":>9s} {"RMSE/CRB":>8s} '
            f'{"cover95":>7s} {"ok":>5s} {"refused":>7s}')
    lines = [f'{PROG}: {res.trials} trials per case, seed {res.seed}; 8 x 8 grid +-25 mm, true '
             'home 40/140 deg; angles rad, lengths mm', head, '-' * len(head)]
    for r in res.rows:
        ratio = '-' if r.ratio is None else f'{r.ratio:.2f}'
        cover = '-' if r.coverage is None else f'{r.coverage:.3f}'
        rmse = _small(r.name, r.rmse) if r.ratio is not None else (
            f'{_small(r.name, r.max_abs_error)}*')
        lines.append(f'{r.case:16s} {r.mode:12s} {r.method:9s} {r.param_set:12s} {r.name:7s} '
                     f'{_value(r.name, r.true):>10s} {_value(r.name, r.mean):>10s} '
                     f'{rmse:>9s} {_small(r.name, r.crb):>9s} {ratio:>8s} {cover:>7s} '
                     f'{r.n_ok:>5d} {r.n_refused:>7d}')
    lines.append('* sigma 0: the largest error over the trials (exact recovery). ok: converged '
                 'trials; refused: of those, estimates identify() would not adopt (interval too '
                 'wide)')
    for k, v in res.failures.items():
        lines.append(f'failures in {k}: {v}')
    lines.append(f'{res.seconds:.1f} s')
    return '\n'.join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    # ROS arguments (ros2 run passes --ros-args ...) are not ours
    args_list, _ = split_args(sys.argv[1:] if argv is None else argv)
    try:
        args = _parser().parse_args(args_list)
        if args.trials < 1:
            raise UsageError('--trials must be at least 1')
        res = study.run_study(trials=args.trials, seed=args.seed, cases=args.cases,
                              modes=args.modes, methods=args.methods, param_sets=args.params)
    except UsageError as exc:
        print(f'{PROG}: error: {exc}', file=sys.stderr)
        return 2
    except SystemExit as exc:
        return int(exc.code or 0)
    except Exception as exc:  # noqa: BLE001 - one line, never a traceback
        print(f'{PROG}: error: unexpected {type(exc).__name__}: {exc}'.splitlines()[0],
              file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps(res.to_dict(), allow_nan=False))
    else:
        print(table(res))
    return 0


if __name__ == '__main__':
    sys.exit(main())
