#!/usr/bin/env python3
"""Does the predicted 95 % region hold 95 % of the held-out errors? Exits 1 when it does not.

    source scripts/env.sh && python bench/bench_prediction_coverage.py [--quick]
        [--profile paper_simulation] [--simulator model|rig|paper_realistic] [--trials 2000]
        [--poses 5] [--seed 0] [--mode displacement] [--param-set home+lengths] [--method nlr]

Each trial is one calibration, simulated in-process as the rig would measure it: the sweep
plan of the calibration node's defaults (grid 7 x 7 +-25 mm around the nominal home point, 50
samples per point, displacement mode zeroed at home) commanded through the nominal model on
the profile's true robot (``kinematics`` + the interferometer's measurement equation
``measurement`` + Gaussian noise of the simulated sensor's default sigma per sample,
1e-5 m per axis: ``study.simulate_sweep``), identified with ``identify`` as the node does.
Then, at ``--poses`` random reachable, not near-singular poses of the whole workspace (joint
increments dq from the home index drawn from the identified model's workspace lattice), the
held-out error is e = true end point - the identified model's end point
(F(p.home + dq, p) - F(p^.home + dq, p^): the error of corrected_pose), and the prediction is
its covariance C = J_p S J_p^T from the fit's covariance S (identification.prediction).

Figures:
* coverage: the fraction of held-out errors inside the predicted 95 % ellipse
  (e^T C^-1 e <= k, k = 2 F_0.95(2, dof) for the fit's estimated noise scale:
  ``prediction.quantile95``); target 93-97 % inside the model. Its 95 % Clopper-Pearson
  interval is computed on the first pose of every trial (independent calibrations); the pooled
  figure over all poses has a cluster-robust interval (the poses of one calibration share
  its parameter error, so they are not independent). Also inside / outside the sweep region.
* the radius figure's coverage (|e| <= semi-major axis x sqrt(k)): above 95 %,
  since the circle holds the ellipse.
* the optimism factor: by how much the predicted region must grow to hold 95 % of the errors,
  as the 95th percentile of |e| / radius95 (radius form) and sqrt(P95(e^T C^-1 e / k))
  (ellipse form). Inside the model the ellipse form is ~1; on a profile with errors outside
  the model (``paper_realistic``) it says "the prediction is optimistic by this factor".

``coverage_run(simulator, ...)`` takes any ``Simulator`` (``sweep(targets, rng)`` the recorded
sweep, ``true_points(dq, rng)`` where the robot really is at joint increments dq): a plant with
unmodelled errors plugs in there without changing the figures. In displacement mode every
figure is also given relative to the zero point (the relative map of the report).

``--simulator paper_realistic`` (or ``rig`` with ``--profile``) is such a plant: each
calibration is a run of the real procedure on ``bench/sim_rig.py`` (Controller, simulated
drives with the profile's backlash, eccentric encoders, pin clearance and thermal growth, the
interferometer model with its drift and cosine error, simulated time), the held-out poses
are driven to on that rig afterwards (``RigSimulator``); default 100 calibrations x 20 poses.
With a profile whose unmodelled errors are on, the coverage target does not apply (the model
is inadequate by construction): the figure is the optimism factor, with a 95 % interval from
resampling whole calibrations and its value in five blocks of seeds (``optimism_spread``), and
the exit code is 0 whenever some pose was measured. ``--simulator rig`` on a profile without
them (paper_simulation) checks the adapter itself against the 93-97 % target.
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Protocol

import numpy as np
from scipy import stats

from fivebar_calibration import settings as cfg
from fivebar_calibration.identification import identify
from fivebar_calibration.identification.analysis import prediction as pr
from fivebar_calibration.identification.study import simulate_sweep
from fivebar_calibration.sweep.record import Sweep
from fivebar_driver.control import params as driver_params
from fivebar_driver.control.controller import MOVING
from fivebar_driver.nodes import interferometer_params
from fivebar_driver.sim.plant_errors import Unmodelled
from fivebar_driver.sim.profiles import ProfileError, SimProfile, load_profile
from fivebar_interfaces_py.contract import names
from fivebar_interfaces_py.model import kinematics as kin

sys.path.insert(0, str(Path(__file__).resolve().parent))   # sim_rig, beside this file

TARGET = (0.93, 0.97)
#: --simulator: inside the model, the rig on --profile, the rig on paper_realistic.
SIMULATORS = ('model', 'rig', 'paper_realistic')


def _default(specs, name: str):
    return next(s for s in specs if s.name == name).default


def default_sensor_sigma() -> float:
    """The simulated interferometer's default noise per sample and axis, m."""
    return float(max(_default(interferometer_params.SIM_SENSOR_PARAMS, names.P_NOISE_SIGMA)))


def default_joint_limits() -> tuple[list[float], list[float]]:
    """The driver's default joint limits (lower, upper), rad: the poses it can be sent to."""
    return (list(_default(driver_params.DRIVER_PARAMS, names.P_JOINT_LOWER)),
            list(_default(driver_params.DRIVER_PARAMS, names.P_JOINT_UPPER)))


class Simulator(Protocol):
    """What a coverage run needs of a simulated rig."""

    def sweep(self, targets: np.ndarray, rng: np.random.Generator) -> Sweep:
        """The sweep the calibration would record at ``targets`` (N, 2) m."""

    def true_points(self, dq: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """Where the robot really is (K, 2) m, base frame, at joint increments dq (K, 2) rad.
        NaN rows: poses the rig refused (left out). A simulator may also have
        ``zero_truth()``: where the robot was when the interferometer was zeroed (2,) m."""


@dataclass
class ModelSimulator:
    """A robot inside the model: rigid links, exact encoders, a Gaussian interferometer."""

    truth: kin.FiveBarParams
    mode: str = 'displacement'
    sigma: float = 1e-5            # per sample and axis, m
    n_samples: int = 50
    rotation: float = 0.0          # interferometer frame, rad
    nominal: kin.FiveBarParams = kin.NOMINAL

    def sweep(self, targets: np.ndarray, rng: np.random.Generator) -> Sweep:
        return simulate_sweep(self.truth, targets, mode=self.mode, nominal=self.nominal,
                              noise=self.sigma, rng=rng, rotation=self.rotation,
                              n_samples=self.n_samples)

    def true_points(self, dq: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        return kin.forward(self.truth.home + dq, self.truth).values


@dataclass
class RigSimulator:
    """A robot with the profile's errors outside the model (``plant_errors``: backlash, encoder
    eccentricity, pin clearance, thermal growth; sensor drift and cosine error), measured
    through ``bench/sim_rig.py``: every sweep is one run of the calibration procedure on a
    fresh ``SimRig`` (the driver's Controller over the simulated drives, the interferometer
    model, simulated time; the node's default settings and adoption, no verification, no
    plots), read back from the run's sweep.csv. The held-out poses are then driven to on that
    rig, on the adopted calibration, one after another as a user would (so each is approached
    from where the last one was, and the links keep warming), and the true end point read at
    rest after ``settle`` s.
    """

    profile: SimProfile
    sigma: float = 1e-5            # per sample and axis, m
    settle: float = cfg.Settings.settle_time   # s at rest before a held-out truth is read
    mode: str = 'displacement'
    rig: object = None             # the last calibration's SimRig
    sim_seconds: list[float] = field(default_factory=list)

    def sweep(self, targets: np.ndarray, rng: np.random.Generator) -> Sweep:
        from sim_rig import SimRig, run_procedure

        from fivebar_calibration.formats.sweep_csv import read_sweep
        rig = SimRig(self.profile, sigma=self.sigma, seed=int(rng.integers(2 ** 31)),
                     mode=self.mode)
        points = tuple(float(v) for v in np.asarray(targets, dtype=float).ravel())
        with tempfile.TemporaryDirectory(prefix='fivebar-coverage-') as out:
            s = cfg.Settings(plan='list', points=points, mode=self.mode, output_dir=out,
                             verify=False, plots=False, record_bag=False)
            _, result = run_procedure(rig, s, '/bench_prediction_coverage')
            if not result.get('success'):
                raise RuntimeError(f'calibration run failed: {result.get("message")}')
            sweep = read_sweep(result['files']['sweep_csv'])
        self.rig = rig
        self.sim_seconds.append(rig.time)
        return sweep

    def zero_truth(self) -> np.ndarray:
        """The true end point (2,) m when the last calibration zeroed the interferometer."""
        return np.asarray(self.rig.zero_point, dtype=float)   # type: ignore[attr-defined]

    def true_points(self, dq: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """The rig's true end point after a move to each dq in turn; a move the driver refuses
        (its straight joint path would cross a singularity) goes by way of home, as a user
        would route it; NaN where even that is refused."""
        if self.rig is None:
            raise RuntimeError('true_points before any sweep')
        out = np.full((len(dq), 2), np.nan)
        for i, d in enumerate(np.atleast_2d(dq)):
            if self._move(d) or (self._move(np.zeros(2)) and self._move(d)):
                out[i] = self.rig.true_point()  # type: ignore[attr-defined]
        return out

    def _move(self, dq: np.ndarray) -> bool:
        """Move to joint increments dq from the home index and settle; False if refused."""
        rig, ctl = self.rig, self.rig.controller   # type: ignore[attr-defined]
        ctl.model = rig.model()   # the driver runs on the adopted calibration
        if ctl.move_joints(ctl.home + dq):
            return False
        rig._run_until(lambda: ctl.state == MOVING, 'held-out pose')  # type: ignore
        rig.advance(self.settle)   # type: ignore[attr-defined]
        return True


@dataclass
class Coverage:
    """Per held-out pose: trial index, d2 = e^T C^-1 e / k (1 on the region's boundary), |e|,
    radius95, inside the sweep hull. In displacement mode ``relative`` holds the same for the
    error relative to the zero point (what a displacement interferometer zeroed there sees)."""

    trial: list[np.ndarray] = field(default_factory=list)
    d2: list[np.ndarray] = field(default_factory=list)
    err: list[np.ndarray] = field(default_factory=list)
    radius: list[np.ndarray] = field(default_factory=list)
    in_region: list[np.ndarray] = field(default_factory=list)
    failures: int = 0
    messages: list[str] = field(default_factory=list)
    relative: Coverage | None = None

    def arrays(self) -> dict[str, np.ndarray]:
        return {k: np.concatenate(getattr(self, k)) if getattr(self, k) else np.zeros(0)
                for k in ('trial', 'd2', 'err', 'radius', 'in_region')}

    def add(self, t: int, err: np.ndarray, cov2: np.ndarray, dof: int | None,
            in_region: np.ndarray) -> None:
        # d2 / k <= 1 inside the region, the same test for every trial's own dof
        self.trial.append(np.full(err.shape[0], t))
        self.d2.append(pr.mahalanobis2(err, cov2) / pr.quantile95(dof))
        self.err.append(np.linalg.norm(err, axis=1))
        self.radius.append(pr.radius95(cov2, dof))
        self.in_region.append(in_region)


def coverage_run(sim: Simulator, targets: np.ndarray, trials: int, poses: int,
                 rng: np.random.Generator, *, param_set: str, method: str,
                 step: float = 0.002, limits: tuple | None = None,
                 progress=None) -> Coverage:
    """``trials`` calibrations of ``sim`` and ``poses`` held-out poses each (module docstring);
    ``limits``: (lower, upper) joint limits of the held-out poses, rad. In displacement mode
    the error relative to the zero point too: its truth is ``sim.zero_truth()`` when the
    simulator has one (where the rig stood when it was zeroed), else ``true_points(zero_dq)``."""
    out = Coverage()
    pool: np.ndarray | None = None
    for t in range(trials):
        sweep = sim.sweep(targets, rng)
        rep = identify(sweep, method=method, param_set=param_set)
        best = rep.methods.get(rep.preferred or '')
        if not rep.success or best is None or best.covariance is None:
            out.failures += 1
            out.messages.append(rep.message)
            continue
        p_hat = rep.params
        if pool is None:   # joint increments of the reachable lattice of the first model
            lower, upper = limits or (None, None)
            pool = pr.workspace(p_hat, step, lower=lower, upper=upper).q - p_hat.home
        dq = pool[rng.integers(0, pool.shape[0], poses)]
        believed = kin.forward(p_hat.home + dq, p_hat)
        dq, at = dq[believed.ok], believed.values[believed.ok]
        zero_dq = np.asarray(sweep.zero_dq, dtype=float) if rep.mode == 'displacement' else None
        true = sim.true_points(dq, rng)
        if zero_dq is not None:   # where the robot was when the interferometer was zeroed
            zero_truth = getattr(sim, 'zero_truth', None)
            true_zero = zero_truth() if zero_truth else sim.true_points(zero_dq[None], rng)[0]
        keep = np.all(np.isfinite(true), axis=1)   # a pose the rig refused is left out
        dq, at, true = dq[keep], at[keep], true[keep]
        q_hat, region = p_hat.home + dq, pr.inside_hull(at, targets)
        out.add(t, true - at, pr.position_covariance(q_hat, p_hat, best.covariance, best.names),
                best.dof, region)
        if zero_dq is not None and np.all(np.isfinite(true_zero)):
            zq = p_hat.home + zero_dq
            rel = (true - true_zero) - (at - kin.forward(zq, p_hat).values)
            out.relative = out.relative or Coverage()
            out.relative.add(t, rel, pr.position_covariance(q_hat, p_hat, best.covariance,
                                                            best.names, zq), best.dof, region)
        if progress:
            progress(t)
    return out


def clopper_pearson(k: int, n: int, level: float = 0.95) -> tuple[float, float]:
    a = 1.0 - level
    lo = 0.0 if k == 0 else float(stats.beta.ppf(a / 2, k, n - k + 1))
    hi = 1.0 if k == n else float(stats.beta.ppf(1 - a / 2, k + 1, n - k))
    return lo, hi


def cluster_interval(hit: np.ndarray, cluster: np.ndarray) -> tuple[float, float, float]:
    """Pooled fraction and its 95 % interval with a cluster-robust (per-trial) variance."""
    ids, inv = np.unique(cluster, return_inverse=True)
    k, m = np.bincount(inv, hit.astype(float)), np.bincount(inv)
    p = k.sum() / m.sum()
    g = ids.size
    var = np.sum((k - p * m) ** 2) / m.sum() ** 2 * g / max(g - 1, 1)
    half = 1.96 * math.sqrt(var)
    return float(p), float(p - half), float(p + half)


def figures(cov: Coverage) -> dict:
    a = cov.arrays()
    if a['d2'].size == 0:
        return {'poses': 0}
    inside = a['d2'] <= 1.0
    first = np.r_[True, a['trial'][1:] != a['trial'][:-1]]
    k, n = int(inside[first].sum()), int(first.sum())
    out = {
        'poses': int(inside.size), 'trials': n, 'failures': cov.failures,
        'coverage_independent': (k / n, *clopper_pearson(k, n)),
        'coverage_pooled': cluster_interval(inside, a['trial']),
        'radius_coverage': float(np.mean(a['err'] <= a['radius'])),
        'optimism_radius': float(np.percentile(a['err'] / a['radius'], 95)),
        'optimism_ellipse': float(math.sqrt(np.percentile(a['d2'], 95))),
        'p95_error': float(np.percentile(a['err'], 95)),
        'median_radius': float(np.median(a['radius'])),
    }
    for label, sel in (('in_region', a['in_region']), ('outside_region', ~a['in_region'])):
        if sel.any():
            out[f'coverage_{label}'] = (float(inside[sel].mean()), int(sel.sum()))
    return out


def optimism_spread(cov: Coverage, rng: np.random.Generator, resamples: int = 2000,
                    blocks: int = 5) -> dict:
    """How stable the optimism factors are: a 95 % interval from resampling whole calibrations
    (the poses of one calibration share its parameter error), and the factors of ``blocks``
    consecutive, equal groups of calibrations (seeds)."""
    a = cov.arrays()
    ids, inv = np.unique(a['trial'], return_inverse=True)
    ratio, d2 = a['err'] / a['radius'], a['d2']

    def factors(sel: np.ndarray) -> tuple[float, float]:
        return (float(np.percentile(ratio[sel], 95)),
                float(math.sqrt(np.percentile(d2[sel], 95))))

    members = [np.flatnonzero(inv == i) for i in range(ids.size)]
    boot = np.array([factors(np.concatenate([members[j] for j in
                                             rng.integers(0, ids.size, ids.size)]))
                     for _ in range(resamples)])
    groups = np.array_split(np.arange(ids.size), min(blocks, ids.size))
    per_block = np.array([factors(np.isin(inv, g)) for g in groups])
    return {'radius_interval': tuple(np.percentile(boot[:, 0], [2.5, 97.5])),
            'ellipse_interval': tuple(np.percentile(boot[:, 1], [2.5, 97.5])),
            'radius_blocks': per_block[:, 0].tolist(), 'ellipse_blocks': per_block[:, 1].tolist(),
            'block_size': [int(g.size) for g in groups]}


def report_optimism(cov: Coverage, title: str, rng: np.random.Generator) -> None:
    """The figure 'the prediction is optimistic by factor X', absolute and relative to the
    zero point, with its spread over calibrations."""
    parts = [('absolute (corrected_pose)', cov)]
    if cov.relative is not None:
        parts.append(('relative to the zero point', cov.relative))
    for label, part in parts:
        fig = figures(part)
        if not fig.get('poses'):
            continue
        sp = optimism_spread(part, rng)
        print(f'OPTIMISM {title}, {label}: held-out P95 |e| {fig["p95_error"] * 1e6:.2f} µm, '
              f'median predicted 95 % radius {fig["median_radius"] * 1e6:.2f} µm, coverage '
              f'{fig["coverage_pooled"][0]:.1%}')
        for form, key in (('radius', 'optimism_radius'), ('ellipse', 'optimism_ellipse')):
            lo, hi = sp[f'{form}_interval']
            blocks = ', '.join(f'{v:.2f}' for v in sp[f'{form}_blocks'])
            print(f'  {form} form: optimistic by {fig[key]:.2f} (95 % interval over '
                  f'calibrations [{lo:.2f}, {hi:.2f}]; blocks of {sp["block_size"][0]} '
                  f'calibrations: {blocks})')


def report(fig: dict, title: str, seconds: float, inside_model: bool = True) -> bool:
    """Print the figures; True when the independent coverage is inside TARGET (a target only
    ``inside_model``: outside it the verdict is left out)."""
    if not fig.get('poses'):
        print(f'RESULT {title}: no held-out poses (every calibration failed)')
        return False
    c, lo, hi = fig['coverage_independent']
    cp, plo, phi = fig['coverage_pooled']
    print(f'[{title}] {fig["trials"]} calibrations ({fig["failures"]} failed), '
          f'{fig["poses"]} held-out poses')
    print(f'  pooled over all poses: {cp:.2%} (cluster-robust 95 % interval '
          f'[{plo:.2%}, {phi:.2%}])')
    for label in ('in_region', 'outside_region'):
        if f'coverage_{label}' in fig:
            v, n = fig[f'coverage_{label}']
            print(f'  {label.replace("_", " ")} (sweep hull): {v:.2%} of {n} poses')
    print(f'  radius figure (circle) coverage: {fig["radius_coverage"]:.2%}; '
          f'held-out P95 |e| {fig["p95_error"] * 1e6:.3f} µm, median predicted radius '
          f'{fig["median_radius"] * 1e6:.3f} µm')
    print(f'  optimism factor: P95(|e| / radius95) = {fig["optimism_radius"]:.3f}; '
          f'ellipse scale sqrt(P95(d2 / k)) = {fig["optimism_ellipse"]:.3f}')
    ok = TARGET[0] <= c <= TARGET[1]
    print(f'RESULT {title}: coverage of the predicted 95 % region {c:.2%} (Clopper-Pearson 95 % '
          f'[{lo:.2%}, {hi:.2%}], first pose of each calibration): '
          f'{("ok" if ok else "MISSED") if inside_model else "no target outside the model"} '
          f'(target {TARGET[0]:.0%}-{TARGET[1]:.0%} inside the model) '
          f'[{seconds:.0f} s]')
    return ok


def write_map(path: str, sim: Simulator, targets: np.ndarray, rng: np.random.Generator,
              param_set: str, method: str) -> None:
    """The accuracy map of one calibration (the node's PNG) and its figures in µm."""
    from fivebar_calibration.output import plots
    sweep = sim.sweep(targets, rng)
    rep = identify(sweep, method=method, param_set=param_set)
    lower, upper = default_joint_limits()
    amap = pr.from_report(rep, pr.swept_points(rep.params, sweep.dq), sweep.zero_dq,
                          lower=lower, upper=upper)
    if amap is None:
        print(f'map: no covariance ({rep.message})')
        return
    plots.accuracy_map(path, amap)
    fig = amap.summary()
    for label, part in (('absolute', fig), ('relative', fig.get('relative_to_zero_point'))):
        if part:
            reg, ws = part['sweep_region'], part['workspace']
            print(f'map {label}: region mean {reg["mean"] * 1e6:.2f} max {reg["max"] * 1e6:.2f} '
                  f'µm; workspace mean {ws["mean"] * 1e6:.2f} max {ws["max"] * 1e6:.2f} µm')
    print(f'map written to {path}')


def _simulator(args, prof: SimProfile, s: cfg.Settings) -> Simulator:
    if args.simulator == 'model':
        return ModelSimulator(prof.truth, args.mode, default_sensor_sigma(), s.samples_per_point,
                              prof.frame_rotation)
    return RigSimulator(prof, default_sensor_sigma(), mode=args.mode)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--profile', default='paper_simulation')
    ap.add_argument('--simulator', default='model', choices=SIMULATORS,
                    help='model: the profile inside the model (study.simulate_sweep); rig: the '
                         "profile's robot with its unmodelled errors through bench/sim_rig.py; "
                         'paper_realistic: rig on the paper_realistic profile')
    ap.add_argument('--trials', type=int, help='calibrations (default 2000; rig 100)')
    ap.add_argument('--poses', type=int, help='held-out poses each (default 5; rig 20)')
    ap.add_argument('--seed', type=int, default=0)
    ap.add_argument('--mode', default=cfg.Settings.mode)
    ap.add_argument('--param-set', default=cfg.Settings.param_set)
    ap.add_argument('--method', default='nlr')
    ap.add_argument('--quick', action='store_true', help='200 trials (rig: 20)')
    ap.add_argument('--map', metavar='PNG', help='also write the map of the first calibration')
    args = ap.parse_args(argv)
    rig = args.simulator != 'model'
    if args.simulator == 'paper_realistic':
        args.profile = 'paper_realistic'
    try:
        prof = load_profile(args.profile)
    except ProfileError as exc:
        print(f'error: {exc}', file=sys.stderr)
        return 2
    trials = args.trials or ((20 if rig else 200) if args.quick else (100 if rig else 2000))
    poses = args.poses or (20 if rig else 5)
    s = cfg.Settings()
    targets = kin.grid(s.grid_size, s.half_width, kin.home_point(kin.NOMINAL))
    sim = _simulator(args, prof, s)
    print(f'[{os.cpu_count()}-core {platform.machine()} {platform.processor() or ""}, Python '
          f'{platform.python_version()}, load average {os.getloadavg()[0]:.2f}] profile '
          f'{prof.name} ({args.simulator}), {args.mode}, {args.param_set}, {args.method}, grid '
          f'{s.grid_size}x{s.grid_size} +-{s.half_width * 1e3:g} mm, {s.samples_per_point} '
          f'samples of sigma {default_sensor_sigma() * 1e3:g} mm, {trials} calibrations x '
          f'{poses} poses, seed {args.seed}')
    if args.map:
        write_map(args.map, sim, targets, np.random.default_rng(args.seed), args.param_set,
                  args.method)
    t0 = time.perf_counter()
    cov = coverage_run(sim, targets, trials, poses, np.random.default_rng(args.seed),
                       param_set=args.param_set, method=args.method,
                       limits=default_joint_limits())
    seconds = time.perf_counter() - t0
    title = f'coverage {prof.name}{" (rig)" if rig else ""}'
    outside = rig and prof.unmodelled != Unmodelled()   # errors outside the model are on
    ok = report(figures(cov), title, seconds, inside_model=not outside)
    report_optimism(cov, prof.name, np.random.default_rng(args.seed + 1))
    if outside:   # the coverage target does not apply there: the factor is the figure
        print(f'[{seconds:.0f} s wall, load average {os.getloadavg()[0]:.2f}]')
        return 0 if figures(cov).get('poses') else 1
    return 0 if ok else 1


if __name__ == '__main__':
    sys.exit(main())
