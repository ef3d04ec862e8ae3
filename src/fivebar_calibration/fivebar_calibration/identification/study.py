"""Monte Carlo study of the identification under the paper's simulation conditions (IV.A).

Conditions (docs/paper.md): nominal e, l1, l2 = 25, 70, 100 mm, home 45 deg / 135 deg; true home
40 deg / 140 deg; 8 x 8 grid +-25 mm around the nominal home point (64 points); noise sigma 0,
0.01, 0.001 mm per axis; with or without dL = (de, dl1, dl2) = (-0.03, +0.03, -0.03) mm. The
controller commands dq_i = I(P_d,i, nominal) - nominal home; the robot reaches
P_a,i = F(true home + dq_i, true lengths); the interferometer reads R^T(P_a,i - P_a,zero)
(displacement, zeroed at home) or R^T P_a,i (absolute), plus noise.

For every case, measurement model, method and free set it reports over seeded trials: the mean
estimate, the RMSE against the truth, the Cramer-Rao bound from the same Jacobian at the truth
(sigma sqrt(diag((J^T J)^-1)) of the fitted model), RMSE / CRB, and the coverage of the 95 %
intervals. With dL present a fit of the home alone is a wrong model: its bias shows as RMSE / CRB
far above 1 and a low coverage (the CRB then only says what the noise alone would allow).
Noise is drawn once per case, model and trial and shared by the methods (common random
numbers), so their differences are not sampling noise. The fits go through ``identify``, the
same path the calibration node takes.

``simulate_sweep`` builds a Sweep with a known truth (tests and benches use it too).
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from fivebar_calibration.identification import facade
from fivebar_calibration.identification import methods as mth
from fivebar_calibration.identification import model_fit as mf
from fivebar_calibration.identification import param_sets as ps
from fivebar_calibration.sweep.record import Sweep, make_meta
from fivebar_interfaces_py.model import kinematics as kin
from fivebar_interfaces_py.model import measurement as meas_eq

PAPER_TRUE_HOME = (math.radians(40.0), math.radians(140.0))
PAPER_DL = (-0.03e-3, 0.03e-3, -0.03e-3)
#: Study cases: id -> (sigma per axis, m; with dL).
CASES = {
    '0': (0.0, False), '0.01': (0.01e-3, False), '0.001': (0.001e-3, False),
    '0+dL': (0.0, True), '0.01+dL': (0.01e-3, True), '0.001+dL': (0.001e-3, True),
}
MODES = meas_eq.MODES
METHODS = mth.SINGLE


def paper_truth(with_dl: bool) -> kin.FiveBarParams:
    lengths = kin.NOMINAL.link_lengths + (np.array(PAPER_DL) if with_dl else 0.0)
    return kin.FiveBarParams.from_lengths(PAPER_TRUE_HOME, lengths)


def paper_grid(n: int = 8, half_width: float = 0.025) -> np.ndarray:
    return kin.grid(n, half_width, kin.home_point(kin.NOMINAL))


def simulate_sweep(
    true: kin.FiveBarParams, targets: np.ndarray, *, mode: str,
    nominal: kin.FiveBarParams = kin.NOMINAL, noise: float | Sequence[float] = 0.0,
    rng: np.random.Generator | None = None, rotation: float = 0.0,
    zero_dq: Sequence[float] = (0.0, 0.0), n_samples: int = 1, dq_quantum: float = 0.0,
) -> Sweep:
    """A sweep of ``targets`` (N, 2) commanded through ``nominal`` on the robot ``true``.

    ``noise`` is the per-sample standard deviation per axis (m); each reading averages
    ``n_samples`` samples, so its noise is noise / sqrt(n_samples). The std column is the
    samples' sample standard deviation (drawn from its chi distribution), or ``noise`` itself
    when n_samples == 1. ``dq_quantum`` rounds the joint increments to encoder counts (rad).
    """
    targets = np.atleast_2d(np.asarray(targets, dtype=float))
    rng = np.random.default_rng() if rng is None else rng
    sig = np.broadcast_to(np.asarray(noise, dtype=float), (2,))
    dq = kin.inverse(targets, nominal).values - nominal.home
    if dq_quantum > 0:
        dq = np.round(dq / dq_quantum) * dq_quantum
    zero = kin.forward(true.home + np.asarray(zero_dq, dtype=float), true).values
    clean = meas_eq.to_measurement_frame(kin.forward(true.home + dq, true).values, mode, zero,
                                         rotation)
    n = targets.shape[0]
    meas = clean + rng.standard_normal((n, 2)) * sig / math.sqrt(n_samples)
    if n_samples > 1:
        std = sig * np.sqrt(rng.chisquare(n_samples - 1, (n, 2)) / (n_samples - 1))
    else:
        std = np.broadcast_to(sig, (n, 2)).copy()
    meta = make_meta(mode, nominal, zero_dq, noise_sigma=sig.copy() if np.any(sig > 0) else None,
                     rig='simulation')
    return Sweep(targets, dq, meas, std, np.full(n, n_samples), np.arange(n), meta)


@dataclass
class StudyRow:
    """Figures of one parameter in one (case, mode, method, param_set) configuration."""

    case: str
    mode: str
    method: str
    param_set: str
    name: str
    true: float
    mean: float
    rmse: float
    crb: float
    ratio: float | None          # RMSE / CRB (None when sigma = 0)
    coverage: float | None       # fraction of trials whose 95 % interval holds the truth
    n_ok: int
    n_trials: int
    max_abs_error: float
    n_refused: int = 0           # trials whose estimate identify() refused to adopt


@dataclass
class StudyResult:
    rows: list[StudyRow]
    trials: int
    seed: int
    seconds: float
    failures: dict[str, str] = field(default_factory=dict)

    def to_dict(self) -> dict:
        return facade.jsonable({
            'trials': self.trials, 'seed': self.seed, 'seconds': self.seconds,
            'conditions': {'grid': '8 x 8, +-25 mm around the nominal home point',
                           'true_home': PAPER_TRUE_HOME, 'dL': PAPER_DL,
                           'nominal_home': kin.NOMINAL.home,
                           'nominal_link_lengths': kin.NOMINAL.link_lengths},
            'rows': [r.__dict__ for r in self.rows], 'failures': self.failures,
        })


def crb(true: kin.FiveBarParams, sweep: Sweep, mode: str, free: str | Sequence[str],
        sigma: float, rotation: float = 0.0) -> np.ndarray:
    """Cramer-Rao bound (standard deviations) of the free parameters at the truth."""
    prob = mf.make_problem(sweep.dq, sweep.meas, mode=mode, nominal=true, free=free,
                           zero_dq=sweep.zero_dq, rotation=rotation)
    j = mf.jacobian(prob.x0, prob)
    return sigma * np.sqrt(np.diag(np.linalg.inv(j.T @ j)))


def truth_vector(true: kin.FiveBarParams, names: Sequence[str],
                 rotation: float = 0.0) -> np.ndarray:
    """The true values of free parameters ``names`` (a tied pair: the mean of its links)."""
    full = dict(zip(ps.FULL_NAMES, np.append(true.vector(), rotation), strict=True))
    return np.array([np.mean([full[s] for s in ps.PARAMETERS[n].slots]) for n in names])


def run_study(
    trials: int = 50, seed: int = 0, cases: Sequence[str] = tuple(CASES),
    modes: Sequence[str] = MODES, methods: Sequence[str] = METHODS,
    param_sets: Sequence[str] = ('home',), grid_n: int = 8, half_width: float = 0.025,
) -> StudyResult:
    """Run the Monte Carlo study; see the module docstring. Deterministic for a seed."""
    unknown = [c for c in cases if c not in CASES]
    if unknown:
        raise ValueError(f'unknown case(s) {", ".join(unknown)}; known: {", ".join(CASES)}')
    for m in modes:
        if m not in MODES:
            raise ValueError(f'mode must be one of {", ".join(MODES)}, got {m!r}')
    for m in methods:
        if m not in METHODS:
            raise ValueError(f'method must be one of {", ".join(METHODS)}, got {m!r}')
    for name in param_sets:
        ps.get(name)
    if trials < 1:
        raise ValueError('trials must be at least 1')
    t0 = time.perf_counter()
    targets = paper_grid(grid_n, half_width)
    configs = [(m, pset) for m in methods
               for pset in ((mth.ITERATIVE_SET,) if m == 'iterative' else param_sets)]
    configs = list(dict.fromkeys(configs))
    rows: list[StudyRow] = []
    failures: dict[str, str] = {}
    for ci, case in enumerate(cases):
        for mi, mode in enumerate(modes):
            rng = np.random.default_rng([seed, ci, mi])
            rows += _run_case(case, mode, configs, targets, trials, rng, failures)
    return StudyResult(rows, trials, seed, time.perf_counter() - t0, failures)


def _run_case(case: str, mode: str, configs: list[tuple[str, str]], targets: np.ndarray,
              trials: int, rng: np.random.Generator, failures: dict[str, str]) -> list[StudyRow]:
    """The rows of one case and measurement model: ``trials`` sweeps, every config on each."""
    sigma, with_dl = CASES[case]
    true = paper_truth(with_dl)
    est: dict[tuple[str, str], list[np.ndarray]] = {c: [] for c in configs}
    covered: dict[tuple[str, str], list[np.ndarray]] = {c: [] for c in configs}
    refused = {c: 0 for c in configs}
    sweep0 = None
    for _ in range(trials):
        sweep = simulate_sweep(true, targets, mode=mode, noise=sigma, rng=rng)
        if sweep0 is None:
            sweep0 = sweep
        for method, pset in configs:
            rep = facade.identify(sweep, method=method, param_set=pset)
            res = rep.methods.get(method)
            if res is None or not res.success:
                failures.setdefault(f'{case}/{mode}/{method}/{pset}', rep.message)
                continue
            # the method's own estimate counts even where identify refuses to adopt it (e.g.
            # the iterative method's interval is too wide): that is the accuracy the study
            # measures; the refusals are counted apart
            refused[(method, pset)] += not rep.success
            x = np.array([res.estimates[n] for n in res.names])
            est[(method, pset)].append(x)
            truth = truth_vector(true, res.names)
            ci95 = np.array([res.ci95.get(n, (np.nan, np.nan)) for n in res.names])
            covered[(method, pset)].append((ci95[:, 0] <= truth) & (truth <= ci95[:, 1]))
    assert sweep0 is not None   # trials >= 1 (run_study checks it)
    rows = []
    for method, pset in configs:
        names = ps.get(pset).free
        truth = truth_vector(true, names)
        bound = crb(true, sweep0, mode, names, sigma) if sigma > 0 else np.zeros(len(names))
        e = np.array(est[(method, pset)]).reshape(-1, len(names))
        cov = np.array(covered[(method, pset)]).reshape(-1, len(names))
        n_ok = e.shape[0]
        for j, name in enumerate(names):
            err = e[:, j] - truth[j] if n_ok else np.array([np.nan])
            rmse = float(np.sqrt(np.mean(err ** 2)))
            rows.append(StudyRow(
                case, mode, method, pset, name, float(truth[j]),
                float(np.mean(e[:, j])) if n_ok else float('nan'), rmse,
                float(bound[j]), rmse / bound[j] if sigma > 0 and n_ok else None,
                float(np.mean(cov[:, j])) if sigma > 0 and n_ok else None,
                n_ok, trials, float(np.max(np.abs(err))), refused[(method, pset)]))
    return rows
