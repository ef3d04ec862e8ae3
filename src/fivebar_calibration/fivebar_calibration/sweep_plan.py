"""Which points a calibration sweep visits, and whether the robot may visit them at all.

Pure numpy (no rclpy). A plan is made once, before anything moves, and refused as a whole with one
line per bad point when any point is out of reach, near a singularity, outside the joint limits or
a duplicate (the fault matrix's "unreachable grid refused before motion"). Targets are base-frame
points (m); the joint increments ``dq`` come from the nominal inverse kinematics (paper eq. 7):
ΔQ_d = I(P_d, L_n) - Q_0,nominal, the turn the controller makes from its home index.

Grid points are visited row by row in boustrophedon order (each move to a neighbour).
Held-out verification points sit at the centres of the grid's cells, so they are never points the
fit has seen, and lie inside the swept square where the identified model is trusted.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from fivebar_interfaces_py import kinematics
from fivebar_interfaces_py.kinematics import FiveBarParams

PLAN_KINDS = ('grid', 'list', 'optimal')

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
