"""Which points a calibration sweep visits, and whether the robot may visit them at all.

Pure numpy (no rclpy). A plan is made once, before anything moves, and refused as a whole with one
line per bad point when any point is out of reach, near a singularity, outside the joint limits or
a duplicate (the fault matrix's "unreachable grid refused before motion"). Targets are base-frame
points (m); the joint increments ``dq`` come from the nominal inverse kinematics (paper eq. 7):
ΔQ_d = I(P_d, L_n) - Q_0,nominal, the turn the controller makes from its home index.

Grid points are visited row by row in boustrophedon order (each move to a neighbour).
Held-out verification points sit at the centres of the grid's cells, so they are never points the
fit has seen, and lie inside the swept square where the identified model is trusted.

Sweep practice (``Practice``, ``schedule``): how the plan is swept against backlash and drift:
each point approached directly, along one joint direction after a pre-travel (ISO 230-2), or
from both sides; the plan swept several times; a reference point measured between passes.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from fivebar_interfaces_py.contract import names
from fivebar_interfaces_py.model import kinematics
from fivebar_interfaces_py.model.kinematics import FiveBarParams

PLAN_KINDS = ('grid', 'list', 'optimal')
#: How each sweep point is approached (``Practice.approach``).
DIRECT, UNIDIRECTIONAL, BIDIRECTIONAL = 'direct', 'unidirectional', 'bidirectional'
APPROACHES = (DIRECT, UNIDIRECTIONAL, BIDIRECTIONAL)

#: Two targets closer than this are the same point (m).
DUPLICATE_TOLERANCE = 1e-9


class PlanError(ValueError):
    """The plan cannot be made or must not be run; ``reasons`` lists every bad point."""

    def __init__(self, message: str, reasons: Sequence[str] = ()):
        super().__init__(message)
        self.reasons = list(reasons)


@dataclass(frozen=True)
class PlanSpec:
    """What the user asked for (node parameters, SI)."""

    kind: str = 'grid'
    grid_size: int = 7
    half_width: float = 0.025
    center: Sequence[float] = ()          # empty: the nominal home point
    points: Sequence[float] = ()          # kind 'list': flat x0, y0, x1, y1, ... (m)
    optimal_count: int = 16               # kind 'optimal': k chosen among the grid's points
    verify_count: int = 9                 # held-out points at cell centres (0: none)
    verify_list: Sequence[float] = ()     # explicit held-out points, flat x, y (m)


@dataclass(frozen=True)
class SweepPlan:
    """Sweep targets (N, 2) m, nominal joint increments (N, 2) rad, held-out points (M, 2) m."""

    points: np.ndarray
    dq: np.ndarray
    verify_points: np.ndarray
    description: str
    extra: dict = field(default_factory=dict)

    @property
    def size(self) -> int:
        return int(self.points.shape[0])

    def joint_targets(self, home_position: Sequence[float] | np.ndarray) -> np.ndarray:
        """Believed joint angles to command (N, 2): the driver's current home + ΔQ_d."""
        return np.asarray(home_position, dtype=float)[None, :] + self.dq


def points_from_flat(values: Sequence[float], what: str = 'points') -> np.ndarray:
    """(N, 2) array from a flat x0, y0, x1, y1, ... list (m); ValueError with a reason."""
    v = np.asarray(list(values), dtype=float)
    if v.size % 2:
        raise ValueError(f'{what} needs x, y pairs, got {v.size} values')
    if not np.all(np.isfinite(v)):
        raise ValueError(f'{what} must be finite')
    return v.reshape(-1, 2)


def nominal_dq(points: np.ndarray, nominal: FiveBarParams = kinematics.NOMINAL,
               margin: float = kinematics.DEFAULT_SINGULARITY_MARGIN) -> np.ndarray:
    """ΔQ_d = I(P_d, L_n) - Q_0,nominal for points (N, 2), rad (paper eq. 7)."""
    q = kinematics.inverse(np.atleast_2d(points), nominal, margin).values
    return q - nominal.home[None, :]


def check_points(
    points: np.ndarray, nominal: FiveBarParams = kinematics.NOMINAL,
    margin: float = kinematics.DEFAULT_SINGULARITY_MARGIN,
    home_position: Sequence[float] | np.ndarray | None = None,
    joint_lower: Sequence[float] | None = None, joint_upper: Sequence[float] | None = None,
    label: str = 'point',
) -> list[str]:
    """One line per bad point (reach, singularity, joint limits, duplicate); [] when all are fine.

    The joint limits apply to the believed angles the driver will be commanded: its current
    ``home_position`` (default: nominal home) plus the nominal increments.
    """
    pts = np.atleast_2d(np.asarray(points, dtype=float))
    raw = kinematics.check_points(pts, nominal, margin)
    bad = {int(r.split()[1]) for r in raw}
    reasons = [label + r[len('point'):] for r in raw]
    home = nominal.home if home_position is None else np.asarray(home_position, dtype=float)
    q = home[None, :] + nominal_dq(pts, nominal, margin)
    for i in range(pts.shape[0]):
        if i in bad:
            continue
        for j in range(2):
            lo = None if joint_lower is None or len(joint_lower) != 2 else joint_lower[j]
            hi = None if joint_upper is None or len(joint_upper) != 2 else joint_upper[j]
            if (lo is not None and q[i, j] < lo) or (hi is not None and q[i, j] > hi):
                reasons.append(
                    f'{label} {i} ({pts[i, 0]:.6f}, {pts[i, 1]:.6f}) m: motor_{j + 1} angle '
                    f'{q[i, j]:.6f} rad outside the joint limits [{lo}, {hi}]')
                break
    if pts.shape[0] > 1:
        d = np.linalg.norm(pts[:, None, :] - pts[None, :, :], axis=-1)
        i_idx, j_idx = np.nonzero(np.triu(d < DUPLICATE_TOLERANCE, k=1))
        seen = set()
        for i, j in zip(i_idx.tolist(), j_idx.tolist(), strict=True):
            if j not in seen:
                seen.add(j)
                reasons.append(f'{label} {j} ({pts[j, 0]:.6f}, {pts[j, 1]:.6f}) m: '
                               f'duplicates {label} {i}')
    return reasons


def serpentine(points: np.ndarray, n: int) -> np.ndarray:
    """A raster-ordered n x n grid in boustrophedon order: every other row reversed, so each
    move goes to a neighbour (shorter sweeps than returning to the row start)."""
    rows = np.asarray(points).reshape(n, n, 2).copy()
    rows[1::2] = rows[1::2, ::-1]
    return rows.reshape(-1, 2)


def cell_centres(n: int, half_width: float, center: Sequence[float] | np.ndarray) -> np.ndarray:
    """Centres of the (n-1) x (n-1) cells of the n x n grid, raster order (rows of y)."""
    if n < 2:
        return np.zeros((0, 2))
    s = np.linspace(-half_width, half_width, n)
    mid = 0.5 * (s[:-1] + s[1:])
    xx, yy = np.meshgrid(center[0] + mid, center[1] + mid)
    return np.column_stack([xx.ravel(), yy.ravel()])


def spread_subset(candidates: np.ndarray, count: int) -> np.ndarray:
    """``count`` of a raster-ordered square lattice of candidates, spread evenly over it."""
    m = candidates.shape[0]
    if count <= 0 or m == 0:
        return np.zeros((0, 2))
    if count >= m:
        return candidates.copy()
    side = int(round(math.sqrt(m)))
    k = int(math.ceil(math.sqrt(count)))
    if side * side == m and k <= side:
        idx = np.unique(np.round(np.linspace(0, side - 1, k)).astype(int))
        lattice = np.array([r * side + c for r in idx for c in idx])
    else:
        lattice = np.arange(m)
    if lattice.size > count:
        lattice = lattice[np.unique(np.round(np.linspace(0, lattice.size - 1, count)).astype(int))]
    return candidates[lattice]


OptimalSelector = Callable[[np.ndarray, int, FiveBarParams], np.ndarray]


def make_plan(
    spec: PlanSpec, nominal: FiveBarParams = kinematics.NOMINAL,
    margin: float = kinematics.DEFAULT_SINGULARITY_MARGIN,
    home_position: Sequence[float] | np.ndarray | None = None,
    joint_lower: Sequence[float] | None = None, joint_upper: Sequence[float] | None = None,
    select_optimal: OptimalSelector | None = None,
) -> SweepPlan:
    """Make and check the plan; PlanError naming every bad point when it must not be run.

    ``select_optimal(candidates, k, nominal) -> indices`` picks k of the grid's points (the
    identification library's pose selection); kind 'optimal' is refused without it.
    """
    if spec.kind not in PLAN_KINDS:
        raise PlanError(f'plan must be one of {", ".join(PLAN_KINDS)}, got {spec.kind!r}')
    if len(spec.center) not in (0, 2):
        raise PlanError('grid_center needs 2 values (m) or none for the nominal home point')
    center = (kinematics.home_point(nominal) if len(spec.center) == 0
              else np.asarray(spec.center, dtype=float))
    if not np.all(np.isfinite(center)):
        raise PlanError('grid_center must be finite')
    if spec.kind == 'list':
        try:
            points = points_from_flat(spec.points)
        except ValueError as exc:
            raise PlanError(str(exc)) from None
        if points.shape[0] == 0:
            raise PlanError('plan "list" needs at least one point in points')
        description = f'{points.shape[0]} listed points'
    else:
        if spec.grid_size < 1:
            raise PlanError(f'grid_size must be at least 1, got {spec.grid_size}')
        if not (math.isfinite(spec.half_width) and spec.half_width > 0.0):
            raise PlanError(f'half_width must be positive (m), got {spec.half_width}')
        points = serpentine(kinematics.grid(spec.grid_size, spec.half_width, center),
                            spec.grid_size)
        description = (f'grid {spec.grid_size}x{spec.grid_size} '
                       f'+-{spec.half_width * 1e3:g} mm')
    # every candidate is checked first, so 'optimal' never selects around a bad point silently
    reasons = check_points(points, nominal, margin, home_position, joint_lower, joint_upper)
    if spec.kind == 'optimal' and not reasons:
        if select_optimal is None:
            raise PlanError('plan "optimal" needs pose selection from the identification '
                            'library, which is not available')
        if not 1 <= spec.optimal_count <= points.shape[0]:
            raise PlanError(f'optimal_count must be in 1..{points.shape[0]}, '
                            f'got {spec.optimal_count}')
        try:
            idx = np.asarray(select_optimal(points, spec.optimal_count, nominal), dtype=int)
        except ValueError as exc:
            raise PlanError(f'pose selection refused: {exc}') from None
        points = points[np.sort(idx)]
        description = f'{points.shape[0]} optimal points of the {description}'
    if reasons:
        raise PlanError(f'{len(reasons)} of {points.shape[0]} planned points cannot be visited: '
                        + '; '.join(reasons), reasons)
    if len(spec.verify_list):
        try:
            verify = points_from_flat(spec.verify_list, 'verify_list')
        except ValueError as exc:
            raise PlanError(str(exc)) from None
    elif spec.kind == 'list':
        verify = np.zeros((0, 2))
    else:
        verify = spread_subset(cell_centres(spec.grid_size, spec.half_width, center),
                               spec.verify_count)
    if verify.shape[0]:
        bad = check_points(verify, nominal, margin, home_position, joint_lower, joint_upper,
                           label='verification point')
        if bad:
            raise PlanError(f'{len(bad)} of {verify.shape[0]} verification points cannot be '
                            'visited: ' + '; '.join(bad), bad)
    return SweepPlan(points, nominal_dq(points, nominal, margin), verify, description,
                     {'center': center.tolist()})


def move_time(dq: float, max_velocity: float, max_acceleration: float) -> float:
    """Duration (s) of a rest-to-rest trapezoidal (or triangular) move over |dq| rad."""
    d = abs(float(dq))
    if d == 0.0:
        return 0.0
    if d >= max_velocity ** 2 / max_acceleration:
        return d / max_velocity + max_velocity / max_acceleration
    return 2.0 * math.sqrt(d / max_acceleration)


def physical_budget(joint_path: np.ndarray, max_velocity: float, max_acceleration: float,
                    settle_time: float, dwell: float) -> dict[str, float]:
    """Σ move time + settle + sampling dwell (s) over a path of believed joint angles (K+1, 2).

    Each leg lasts as long as its slower joint (the joints start and stop together).
    """
    path = np.asarray(joint_path, dtype=float)
    legs = np.abs(np.diff(path, axis=0))
    moves = sum(max(move_time(a, max_velocity, max_acceleration) for a in leg) for leg in legs)
    n = legs.shape[0]
    return {'move': moves, 'settle': n * settle_time, 'dwell': n * dwell,
            'total': moves + n * (settle_time + dwell)}


# -- sweep practice: approach direction, repeated passes, reference visits ---------------------
@dataclass(frozen=True)
class Practice:
    """How the plan is swept against backlash and drift (node parameters, SI).

    ``approach``: 'direct' (each point straight from the previous one), 'unidirectional'
    (every arrival moving along ``direction``: the joints first go to target - pre_travel *
    direction, ISO 230-2 style, so backlash is always taken up on the same side) or
    'bidirectional' (each point measured twice, arriving along +direction then -direction: the
    reversal error). ``passes``: times the plan is swept. ``drift_correction``: the reference
    point is measured at the start, between passes and at the end; the drift of its reading is
    removed from the readings. ``reference``: base-frame point (m), () for the home point.
    """

    approach: str = DIRECT
    pre_travel: float = 0.005
    direction: Sequence[float] = (1.0, 1.0)
    passes: int = 1
    drift_correction: bool = False
    reference: Sequence[float] = ()

    @property
    def active(self) -> bool:
        """Whether the sweep differs from one direct pass (the CSV then has the extra columns)."""
        return self.approach != DIRECT or self.passes > 1 or self.drift_correction

    @property
    def sign(self) -> np.ndarray:
        return np.sign(np.asarray(self.direction, dtype=float)).reshape(2)

    def directions(self) -> tuple[int, ...]:
        """The arrival directions per point: 0 direct, +1 along ``direction``, -1 against."""
        return {DIRECT: (0,), UNIDIRECTIONAL: (1,), BIDIRECTIONAL: (1, -1)}[self.approach]

    @property
    def reference_direction(self) -> int:
        """How the zero and the drift reference are always reached: along +direction after a
        pre-travel (1) when the sweep is not direct or the drift is removed (a reference
        reached straight from wherever the sweep was would carry a backlash that changes from
        visit to visit, taken for drift); else straight (0)."""
        return 1 if self.approach != DIRECT or self.drift_correction else 0

    def pre_move(self, joints: np.ndarray, arrival: int) -> np.ndarray | None:
        """The joint angles to command before ``joints`` for this arrival direction, or None."""
        if arrival == 0:
            return None
        return np.asarray(joints, dtype=float) - arrival * self.pre_travel * self.sign

    def describe(self) -> str:
        parts = [self.approach if self.approach == DIRECT else
                 f'{self.approach} (pre-travel {self.pre_travel:g} rad, direction '
                 f'{", ".join(f"{v:+.0f}" for v in self.sign)})']
        if self.passes > 1:
            parts.append(f'{self.passes} passes')
        if self.drift_correction:
            where = ('home point' if len(self.reference) == 0 else
                     f'({self.reference[0]:.6f}, {self.reference[1]:.6f}) m')
            parts.append(f'drift removed (reference {where})')
        return ', '.join(parts)


@dataclass(frozen=True)
class Visit:
    """One measurement of the sweep: plan point ``index`` (reference visit number when
    ``reference``), pass (1-based; a reference visit's is the pass it opens, passes + 1 for
    the last), arrival direction (0, +1, -1), believed joint target and
    the pre-travel joints commanded before it (None: straight there); a held-out point's
    ``pose`` (m, commanded through the driver's model; ``joints`` its expected angles)."""

    index: int
    pass_no: int
    direction: int
    reference: bool
    joints: np.ndarray
    pre: np.ndarray | None
    pose: np.ndarray | None = None


def reference_dq(practice: Practice, nominal: FiveBarParams = kinematics.NOMINAL,
                 margin: float = kinematics.DEFAULT_SINGULARITY_MARGIN) -> np.ndarray:
    """Nominal joint increments (2,) rad of the reference point: 0 for the home point."""
    if len(practice.reference) == 0:
        return np.zeros(2)
    return nominal_dq(np.asarray(practice.reference, dtype=float).reshape(1, 2), nominal,
                      margin)[0]


def schedule(plan: SweepPlan, home_position: Sequence[float] | np.ndarray, practice: Practice,
             ref_dq: np.ndarray | None = None) -> list[Visit]:
    """Every measurement of the sweep in order: per pass a reference visit (drift correction)
    then the plan's points, each once per arrival direction; a last reference visit at the
    end. One direct pass without drift correction is the plan itself."""
    home = np.asarray(home_position, dtype=float)
    targets = plan.joint_targets(home)
    ref = home + (np.zeros(2) if ref_dq is None else np.asarray(ref_dq, dtype=float))
    ref_dir = practice.reference_direction
    visits: list[Visit] = []

    def reference_visit(n: int) -> None:
        # visit n opens pass n + 1; the last one (n = passes) closes the sweep
        visits.append(Visit(n, n + 1, ref_dir, True, ref, practice.pre_move(ref, ref_dir)))
    for p in range(practice.passes):
        if practice.drift_correction:
            reference_visit(p)
        for k in range(plan.size):
            for d in practice.directions():
                visits.append(Visit(k, p + 1, d, False, targets[k],
                                    practice.pre_move(targets[k], d)))
    if practice.drift_correction:
        reference_visit(practice.passes)
    return visits


def joint_path(visits: Sequence[Visit], start: np.ndarray) -> np.ndarray:
    """Believed joint angles (K+1, 2) the schedule moves through from ``start`` (pre-travel
    moves included): the path ``physical_budget`` times."""
    path = [np.asarray(start, dtype=float)]
    for v in visits:
        if v.pre is not None:
            path.append(v.pre)
        path.append(v.joints)
    return np.vstack(path)


def check_schedule(visits: Sequence[Visit], joint_lower: Sequence[float] | None,
                   joint_upper: Sequence[float] | None) -> list[str]:
    """One line per pre-travel position outside the joint limits; [] when all are inside."""
    reasons = []
    lo = np.asarray(joint_lower if joint_lower is not None and len(joint_lower) == 2
                    else (-math.inf, -math.inf), dtype=float)
    hi = np.asarray(joint_upper if joint_upper is not None and len(joint_upper) == 2
                    else (math.inf, math.inf), dtype=float)
    seen = set()
    for v in visits:
        if v.pre is None or (v.index, v.reference, v.direction) in seen:
            continue
        seen.add((v.index, v.reference, v.direction))
        if np.any(v.pre < lo) or np.any(v.pre > hi):
            what = ('home (zeroing)' if v.index < 0 else 'reference visit') if v.reference \
                else f'point {v.index}'
            reasons.append(f'{what}: the pre-travel position {v.pre[0]:.6f}, {v.pre[1]:.6f} rad '
                           f'is outside the joint limits [{list(lo)}, {list(hi)}]')
    return reasons


def checked_schedule(plan: SweepPlan, practice: Practice, nominal: FiveBarParams,
                     margin: float, home_position: Sequence[float] | np.ndarray,
                     joint_lower: Sequence[float] | None = None,
                     joint_upper: Sequence[float] | None = None) -> list[Visit]:
    """``schedule``, checked before anything moves: the drift reference in reach and inside
    the joint limits, every pre-travel position (the one before zeroing at home included)
    inside the joint limits; PlanError naming every bad one."""
    ref_dq = None
    if practice.drift_correction and len(practice.reference):
        bad = check_points(np.asarray(practice.reference, dtype=float).reshape(1, 2), nominal,
                           margin, home_position, joint_lower, joint_upper,
                           label='drift reference')
        if bad:
            raise PlanError('; '.join(bad), bad)
        ref_dq = reference_dq(practice, nominal, margin)
    visits = schedule(plan, home_position, practice, ref_dq)
    home = np.asarray(home_position, dtype=float)
    zeroing = [Visit(-1, 0, 1, True, home, practice.pre_move(home, 1))] \
        if practice.reference_direction else []
    bad = check_schedule(visits + zeroing, joint_lower, joint_upper)
    if bad:
        raise PlanError(f'{len(bad)} pre-travel position(s) cannot be visited: '
                        + '; '.join(bad) + f'; lower {names.P_CAL_PRE_TRAVEL} or change '
                        f'{names.P_CAL_APPROACH_DIRECTION}', bad)
    return visits


def verification_visits(points: np.ndarray, model: FiveBarParams, practice: Practice,
                        nominal: FiveBarParams = kinematics.NOMINAL,
                        margin: float = kinematics.DEFAULT_SINGULARITY_MARGIN) -> list[Visit]:
    """The measurements of one verification: each held-out point commanded as a pose through
    the driver's ``model`` and approached as the sweep points were; with drift correction a
    reference visit (index 0) before them and one (index 1) after, at the driver's home plus
    the reference's joint increments (the spot of the sweep's visits, after an adoption too).
    PlanError (one line) when the model cannot reach a point, before anything moves."""
    visits: list[Visit] = []
    for k, p in enumerate(np.asarray(points, dtype=float).reshape(-1, 2)):
        res = kinematics.inverse(p, model, 0.0)
        if not res.ok:
            raise PlanError(f'held-out point {k} ({p[0]:.6f}, {p[1]:.6f}) m is '
                            f"{kinematics.STATUS_TEXT[int(res.status)]} for the driver's "
                            'model')
        visits += [Visit(k, 1, d, False, res.values, practice.pre_move(res.values, d), p)
                   for d in practice.directions()]
    if practice.drift_correction and visits:
        ref = np.asarray(model.home, dtype=float) + reference_dq(practice, nominal, margin)
        d = practice.reference_direction
        visits = [Visit(0, 1, d, True, ref, practice.pre_move(ref, d)), *visits,
                  Visit(1, 1, d, True, ref, practice.pre_move(ref, d))]
    return visits


def verification_count(points: int, practice: Practice) -> int:
    """Measurements of one verification of ``points`` held-out points (``verification_visits``)."""
    if not points:
        return 0
    return points * len(practice.directions()) + (2 if practice.drift_correction else 0)


def visit_record(visits: Sequence[Visit], reference_target: Sequence[float] | np.ndarray) -> dict:
    """What a recording needs to tell the sweep's measurements apart (JSON-ready): per
    measurement in order [index, pass, direction, reference], and the reference's point (m)."""
    return {'visits': [[int(v.index), int(v.pass_no), int(v.direction), int(v.reference)]
                       for v in visits],
            'reference_target': [float(x) for x in reference_target]}
