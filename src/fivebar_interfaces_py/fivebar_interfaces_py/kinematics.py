"""Five-bar robot model: parameters, forward/inverse kinematics, Jacobians, singularity measures.

Pure numpy, no rclpy: shared by the driver (its controller and its simulated plant) and by the
calibration library. Conventions are those of shared/REFERENCE.md:

* base frame ``fivebar_base``: origin midway between the motor axes, motor 1 at (+e, 0),
  motor 2 at (-e, 0), x right, y away from the base;
* theta_i is the angle of proximal link i from +x, counter-clockwise, in rad;
* assembly mode: the end point C lies to the right of the directed line elbow 1 -> elbow 2
  (the solution farther from the base in the normal workspace);
* working mode: elbow 1 to the right of motor 1 -> C, elbow 2 to the left of motor 2 -> C
  (elbows out), which gives (45 deg, 135 deg) at the nominal home point (0, 0.1162067) m.

Every function is vectorised over leading axes: points and joint angles have shape (..., 2).
Nothing returns NaN: a point out of reach or at a singularity is reported in a status array and
its value is the finite nearest solution (square roots of negative discriminants clipped to 0).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Sequence

import numpy as np

# Status codes of kinematic results (combine with ``status != OK``).
OK = 0
UNREACHABLE = 1
NEAR_IK_SINGULARITY = 2  # a leg stretched out or folded: proximal and distal links aligned
NEAR_DK_SINGULARITY = 3  # distal links aligned: the platform loses stiffness along them
STATUS_TEXT = {
    OK: 'ok',
    UNREACHABLE: 'out of reach',
    NEAR_IK_SINGULARITY: 'near an inverse-kinematics (leg) singularity',
    NEAR_DK_SINGULARITY: 'near a direct-kinematics (parallel) singularity',
}

#: Default singularity margin: |sin| of the relevant link angle below this counts as near.
DEFAULT_SINGULARITY_MARGIN = 0.1

#: Names of the full robot parameter vector, in order (SI: rad, m).
PARAM_NAMES = ('theta10', 'theta20', 'e', 'l11', 'l12', 'l21', 'l22')
PARAM_UNITS = ('rad', 'rad', 'm', 'm', 'm', 'm', 'm')


@dataclass(frozen=True)
class FiveBarParams:
    """Robot parameters.

    ``home`` holds the joint angles (theta10, theta20) at the home index, rad. ``e`` is half the
    distance between the motor axes, m. ``l11``/``l12`` are the proximal links of legs 1/2 and
    ``l21``/``l22`` the distal links, m: the paper's model has l11 = l12 = l1 and l21 = l22 = l2,
    the extended model lets each link have its own length.
    """

    theta10: float = np.pi / 4
    theta20: float = 3 * np.pi / 4
    e: float = 0.025
    l11: float = 0.070
    l12: float = 0.070
    l21: float = 0.100
    l22: float = 0.100

    @classmethod
    def from_lengths(
        cls, home: Sequence[float] = (np.pi / 4, 3 * np.pi / 4),
        link_lengths: Sequence[float] = (0.025, 0.070, 0.100),
    ) -> 'FiveBarParams':
        """Paper model: home (theta10, theta20) and link_lengths (e, l1, l2)."""
        e, l1, l2 = (float(v) for v in link_lengths)
        return cls(float(home[0]), float(home[1]), e, l1, l1, l2, l2)

    @classmethod
    def from_vector(cls, x: Sequence[float]) -> 'FiveBarParams':
        return cls(*(float(v) for v in x))

    def vector(self) -> np.ndarray:
        return np.array([getattr(self, n) for n in PARAM_NAMES], dtype=float)

    @property
    def home(self) -> np.ndarray:
        return np.array([self.theta10, self.theta20])

    @property
    def link_lengths(self) -> np.ndarray:
        """(e, l1, l2) of the paper's model; the mean of the two legs where they differ."""
        return np.array([self.e, 0.5 * (self.l11 + self.l12), 0.5 * (self.l21 + self.l22)])

    @property
    def symmetric(self) -> bool:
        return self.l11 == self.l12 and self.l21 == self.l22

    def with_home(self, home: Sequence[float]) -> 'FiveBarParams':
        return replace(self, theta10=float(home[0]), theta20=float(home[1]))

    def with_lengths(self, link_lengths: Sequence[float]) -> 'FiveBarParams':
        e, l1, l2 = (float(v) for v in link_lengths)
        return replace(self, e=e, l11=l1, l12=l1, l21=l2, l22=l2)

    def validate(self) -> str | None:
        """Return a one-line reason when the parameters cannot describe a five-bar, else None."""
        v = self.vector()
        if not np.all(np.isfinite(v)):
            return 'parameters must be finite'
        if min(self.e, self.l11, self.l12, self.l21, self.l22) <= 0.0:
            return 'e and all link lengths must be positive'
        return None


NOMINAL = FiveBarParams()


@dataclass
class KinematicsResult:
    """Values of a vectorised kinematic call with a per-point status (see STATUS_TEXT)."""

    values: np.ndarray
    status: np.ndarray
    extra: dict = field(default_factory=dict)

    @property
    def ok(self) -> np.ndarray:
        return self.status == OK

    def reasons(self) -> list[str]:
        return [STATUS_TEXT[int(s)] for s in np.ravel(self.status)]


def _motors(p: FiveBarParams) -> tuple[np.ndarray, np.ndarray]:
    return np.array([p.e, 0.0]), np.array([-p.e, 0.0])


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


def elbows(q: np.ndarray, p: FiveBarParams = NOMINAL) -> tuple[np.ndarray, np.ndarray]:
    """Elbow positions (A1, A2), each shape (..., 2), for absolute joint angles q (..., 2)."""
    q = np.asarray(q, dtype=float)
    m1, m2 = _motors(p)
    a1 = m1 + p.l11 * np.stack([np.cos(q[..., 0]), np.sin(q[..., 0])], axis=-1)
    a2 = m2 + p.l12 * np.stack([np.cos(q[..., 1]), np.sin(q[..., 1])], axis=-1)
    return a1, a2


def _sin_between(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    nu = np.linalg.norm(u, axis=-1)
    nv = np.linalg.norm(v, axis=-1)
    den = np.where(nu * nv > 0, nu * nv, 1.0)
    return np.where(nu * nv > 0, np.abs(_cross(u, v)) / den, 0.0)


def singularity_measures(
    q: np.ndarray, c: np.ndarray, p: FiveBarParams = NOMINAL,
) -> tuple[np.ndarray, np.ndarray]:
    """(ik, dk) measures in [0, 1] for joint angles q and end point c, shape (...,).

    ik: the smaller |sin| of the angle between proximal and distal link over both legs (0 when a
    leg is stretched out or folded). dk: |sin| of the angle between the two distal links (0 when
    they are aligned and the direct kinematics degenerates).
    """
    m1, m2 = _motors(p)
    a1, a2 = elbows(q, p)
    c = np.asarray(c, dtype=float)
    ik = np.minimum(_sin_between(a1 - m1, c - a1), _sin_between(a2 - m2, c - a2))
    dk = _sin_between(c - a1, c - a2)
    return ik, dk


def _classify(reach_ok: np.ndarray, ik: np.ndarray, dk: np.ndarray, margin: float) -> np.ndarray:
    status = np.full(np.shape(reach_ok), OK, dtype=np.int8)
    status[dk < margin] = NEAR_DK_SINGULARITY
    status[ik < margin] = NEAR_IK_SINGULARITY
    status[~reach_ok] = UNREACHABLE
    return status


def forward(
    q: np.ndarray, p: FiveBarParams = NOMINAL, margin: float = DEFAULT_SINGULARITY_MARGIN,
) -> KinematicsResult:
    """End point C (..., 2) for absolute joint angles q (..., 2), assembly mode of REFERENCE.md."""
    q = np.asarray(q, dtype=float)
    a1, a2 = elbows(q, p)
    d = a2 - a1
    dist2 = np.sum(d * d, axis=-1)
    dist = np.sqrt(dist2)
    safe = np.where(dist > 0, dist, 1.0)
    # foot point along A1->A2 and height above it
    along = (p.l21 ** 2 - p.l22 ** 2 + dist2) / (2.0 * safe)
    h2 = p.l21 ** 2 - along ** 2
    reach_ok = (h2 >= 0) & (dist > 0)
    h = np.sqrt(np.clip(h2, 0.0, None))
    u = d / safe[..., None]
    right = np.stack([u[..., 1], -u[..., 0]], axis=-1)  # u rotated by -90 deg
    c = a1 + along[..., None] * u + h[..., None] * right
    ik, dk = singularity_measures(q, c, p)
    return KinematicsResult(c, _classify(reach_ok, ik, dk, margin), {'ik': ik, 'dk': dk})


def inverse(
    c: np.ndarray, p: FiveBarParams = NOMINAL, margin: float = DEFAULT_SINGULARITY_MARGIN,
) -> KinematicsResult:
    """Absolute joint angles (..., 2) reaching end point c (..., 2), elbows-out working mode."""
    c = np.asarray(c, dtype=float)
    m1, m2 = _motors(p)
    thetas = []
    reach_ok = np.ones(c.shape[:-1], dtype=bool)
    for m, a, b, sign in ((m1, p.l11, p.l21, -1.0), (m2, p.l12, p.l22, +1.0)):
        d = c - m
        r = np.linalg.norm(d, axis=-1)
        safe = np.where(r > 0, r, 1.0)
        cos_alpha = (a * a + r * r - b * b) / (2.0 * a * safe)
        reach_ok &= (np.abs(cos_alpha) <= 1.0) & (r > 0)
        alpha = np.arccos(np.clip(cos_alpha, -1.0, 1.0))
        thetas.append(np.arctan2(d[..., 1], d[..., 0]) + sign * alpha)
    q = np.stack(thetas, axis=-1)
    ik, dk = singularity_measures(q, c, p)
    return KinematicsResult(q, _classify(reach_ok, ik, dk, margin), {'ik': ik, 'dk': dk})


def _constraint_parts(q: np.ndarray, c: np.ndarray, p: FiveBarParams):
    """u_i = C - A_i and dA_i/dtheta_i for the closure constraints |C - A_i|^2 = l2i^2."""
    q = np.asarray(q, dtype=float)
    a1, a2 = elbows(q, p)
    u1, u2 = c - a1, c - a2
    da1 = p.l11 * np.stack([-np.sin(q[..., 0]), np.cos(q[..., 0])], axis=-1)
    da2 = p.l12 * np.stack([-np.sin(q[..., 1]), np.cos(q[..., 1])], axis=-1)
    return u1, u2, da1, da2


def _solve_jx(u1: np.ndarray, u2: np.ndarray, rhs: np.ndarray) -> np.ndarray:
    """Solve [u1; u2] dC = rhs for dC, rhs shape (..., 2, k); singular rows give 0, never NaN."""
    det = _cross(u1, u2)
    safe = np.where(np.abs(det) > 1e-300, det, 1.0)
    # inverse of [[u1x, u1y], [u2x, u2y]] = 1/det [[u2y, -u1y], [-u2x, u1x]]
    inv = np.stack([
        np.stack([u2[..., 1], -u1[..., 1]], axis=-1),
        np.stack([-u2[..., 0], u1[..., 0]], axis=-1),
    ], axis=-2) / safe[..., None, None]
    out = inv @ rhs
    return np.where((np.abs(det) > 1e-300)[..., None, None], out, 0.0)


def jacobian(q: np.ndarray, p: FiveBarParams = NOMINAL) -> np.ndarray:
    """Analytic dC/dq, shape (..., 2, 2), at absolute joint angles q (..., 2)."""
    c = forward(q, p).values
    u1, u2, da1, da2 = _constraint_parts(q, c, p)
    zeros = np.zeros(u1.shape[:-1])
    rhs = np.stack([
        np.stack([np.sum(u1 * da1, axis=-1), zeros], axis=-1),
        np.stack([zeros, np.sum(u2 * da2, axis=-1)], axis=-1),
    ], axis=-2)
    return _solve_jx(u1, u2, rhs)


def param_jacobian(q: np.ndarray, p: FiveBarParams = NOMINAL) -> np.ndarray:
    """Analytic dC/d(PARAM_NAMES), shape (..., 2, 7), at joint angles q = home + dq.

    The home angles enter through q (q_i = theta_i0 + dq_i), so dC/dtheta_i0 = dC/dq_i.
    """
    q = np.asarray(q, dtype=float)
    c = forward(q, p).values
    u1, u2, da1, da2 = _constraint_parts(q, c, p)
    z = np.zeros(u1.shape[:-1])
    dot = lambda a, b: np.sum(a * b, axis=-1)  # noqa: E731
    cos1, sin1 = np.cos(q[..., 0]), np.sin(q[..., 0])
    cos2, sin2 = np.cos(q[..., 1]), np.sin(q[..., 1])
    # u_i . dC = u_i . dA_i + l2i dl2i; dA1/de = (1, 0), dA2/de = (-1, 0)
    row1 = np.stack([dot(u1, da1), z, u1[..., 0], u1[..., 0] * cos1 + u1[..., 1] * sin1, z,
                     np.full_like(z, p.l21), z], axis=-1)
    row2 = np.stack([z, dot(u2, da2), -u2[..., 0], z, u2[..., 0] * cos2 + u2[..., 1] * sin2,
                     z, np.full_like(z, p.l22)], axis=-1)
    return _solve_jx(u1, u2, np.stack([row1, row2], axis=-2))


def check_points(
    c: np.ndarray, p: FiveBarParams = NOMINAL, margin: float = DEFAULT_SINGULARITY_MARGIN,
) -> list[str]:
    """One line per point of c (N, 2) that is out of reach or near a singularity; [] if all ok."""
    res = inverse(np.atleast_2d(c), p, margin)
    pts = np.atleast_2d(c)
    return [
        f'point {i} ({pts[i, 0]:.6f}, {pts[i, 1]:.6f}) m: {STATUS_TEXT[int(s)]}'
        for i, s in enumerate(res.status) if s != OK
    ]


def home_point(p: FiveBarParams = NOMINAL) -> np.ndarray:
    """End point at the home angles of p, m."""
    return forward(p.home, p).values


def grid(n: int, half_width: float, center: Sequence[float] | None = None) -> np.ndarray:
    """Square n x n grid of points (n*n, 2), +-half_width around center (default nominal home)."""
    if center is None:
        center = home_point(NOMINAL)
    s = np.linspace(-half_width, half_width, n) if n > 1 else np.zeros(1)
    xx, yy = np.meshgrid(center[0] + s, center[1] + s)
    return np.column_stack([xx.ravel(), yy.ravel()])
