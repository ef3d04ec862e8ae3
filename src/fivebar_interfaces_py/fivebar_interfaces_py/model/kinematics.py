"""Five-bar robot model: parameters, forward/inverse kinematics, Jacobians, singularity measures.

Pure numpy, no rclpy: shared by the driver (its controller and its simulated plant) and by the
calibration library. Conventions (docs/paper.md):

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

from collections.abc import Sequence
from dataclasses import dataclass, field, replace

import numpy as np

# Status codes of kinematic results (combine with ``status != OK``).
OK = 0
UNREACHABLE = 1
NEAR_IK_SINGULARITY = 2  # a leg stretched out or folded: proximal and distal links aligned
NEAR_DK_SINGULARITY = 3  # distal links aligned: the platform loses stiffness along them
STATUS_TEXT = {
    OK: 'ok',
    UNREACHABLE: 'out of reach',  # also: only reachable in the other assembly mode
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
        cls, home: Sequence[float] | np.ndarray = (np.pi / 4, 3 * np.pi / 4),
        link_lengths: Sequence[float] | np.ndarray = (0.025, 0.070, 0.100),
    ) -> FiveBarParams:
        """Paper model: home (theta10, theta20) and link_lengths (e, l1, l2)."""
        e, l1, l2 = (float(v) for v in link_lengths)
        return cls(float(home[0]), float(home[1]), e, l1, l1, l2, l2)

    @classmethod
    def from_parameters(
        cls, home: Sequence[float] | np.ndarray, link_lengths: Sequence[float] | np.ndarray,
        extended: Sequence[float] | np.ndarray = (),
    ) -> FiveBarParams:
        """The model a driver's parameters describe: home_position, link_lengths (e, l1, l2)
        and link_lengths_extended (e, l11, l12, l21, l22), which overrides them when set."""
        if len(extended) == 5:
            return cls(float(home[0]), float(home[1]), *(float(v) for v in extended))
        return cls.from_lengths(home, link_lengths)

    @classmethod
    def from_vector(cls, x: Sequence[float] | np.ndarray) -> FiveBarParams:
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

    def with_home(self, home: Sequence[float] | np.ndarray) -> FiveBarParams:
        return replace(self, theta10=float(home[0]), theta20=float(home[1]))

    def with_lengths(self, link_lengths: Sequence[float] | np.ndarray) -> FiveBarParams:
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


def _sin_between(ux: np.ndarray, uy: np.ndarray, vx: np.ndarray, vy: np.ndarray,
                 ) -> np.ndarray:
    """|sin| of the angle between vectors u and v given by components (0 where one is 0)."""
    cross = np.abs(ux * vy - uy * vx)
    n2 = (ux * ux + uy * uy) * (vx * vx + vy * vy)
    if np.all(n2 > 0):
        return cross / np.sqrt(n2)
    return np.where(n2 > 0, cross / np.sqrt(np.where(n2 > 0, n2, 1.0)), 0.0)


def singularity_measures(
    q: np.ndarray, c: np.ndarray, p: FiveBarParams = NOMINAL,
) -> tuple[np.ndarray, np.ndarray]:
    """(ik, dk) measures in [0, 1] for joint angles q and end point c, shape (...,).

    ik: the smaller |sin| of the angle between proximal and distal link over both legs (0 when a
    leg is stretched out or folded). dk: |sin| of the angle between the two distal links (0 when
    they are aligned and the direct kinematics degenerates).
    """
    q = np.asarray(q, dtype=float)
    return _singularity_of(_elbow_terms(q, p), np.asarray(c, dtype=float), p)


def _singularity_of(elbow: tuple[np.ndarray, ...], c: np.ndarray,
                    p: FiveBarParams) -> tuple[np.ndarray, np.ndarray]:
    """``singularity_measures`` from the elbow terms of ``_elbow_terms`` (a1x, a1y, dx, dy) and
    the end points c (..., 2): ``forward`` has the terms already, so the cos and sin of q are
    taken once. In components, not stacked (..., 2) arrays: the driver checks every commanded
    target with this, and for one point numpy's per-call cost is all there is."""
    a1x, a1y, dx, dy = elbow
    a2x, a2y = a1x + dx, a1y + dy
    cx, cy = c[..., 0], c[..., 1]
    d1x, d1y = cx - a1x, cy - a1y   # elbow 1 -> end point
    d2x, d2y = cx - a2x, cy - a2y   # elbow 2 -> end point
    # against the proximal links: motor 1 (e, 0) -> elbow 1, motor 2 (-e, 0) -> elbow 2
    ik = np.minimum(_sin_between(a1x - p.e, a1y, d1x, d1y),
                    _sin_between(a2x + p.e, a2y, d2x, d2y))
    dk = _sin_between(d1x, d1y, d2x, d2y)
    return ik, dk


def _classify(reach_ok: np.ndarray, ik: np.ndarray, dk: np.ndarray, margin: float) -> np.ndarray:
    if np.ndim(reach_ok) == 0:   # one point (every command the driver checks): no arrays
        one = UNREACHABLE if not reach_ok else NEAR_IK_SINGULARITY if ik < margin else \
            NEAR_DK_SINGULARITY if dk < margin else OK
        return np.array(one, dtype=np.int8)
    status = np.full(np.shape(reach_ok), OK, dtype=np.int8)
    status[dk < margin] = NEAR_DK_SINGULARITY
    status[ik < margin] = NEAR_IK_SINGULARITY
    status[~reach_ok] = UNREACHABLE
    return status


@dataclass(frozen=True)
class ForwardTerms:
    """What forward() computes on its way at joint angles q, shape (...,) each, m: elbow 1
    (a1x, a1y), the vector A1 -> A2 (dx, dy) and the end point (cx, cy, views of the result's
    columns). ``forward_terms`` returns them with the end points (references kept, nothing
    computed for them); ``jacobian`` and ``param_jacobian`` at the same q and parameters take
    them instead of the cos/sin of q (fits evaluate the model and its Jacobian at one x: the
    Jacobian then skips 4 cos/sin and the elbows, while holding the terms keeps 4 more arrays
    of the points alive until the next evaluation). The Jacobians from them equal those from q
    to rounding (~1e-16 relative)."""

    a1x: np.ndarray
    a1y: np.ndarray
    dx: np.ndarray
    dy: np.ndarray
    cx: np.ndarray
    cy: np.ndarray


def _elbow_terms(q: np.ndarray, p: FiveBarParams, reuse: ForwardTerms | None = None,
                 ) -> tuple[np.ndarray, ...]:
    """(a1x, a1y, dx, dy) at joint angles q: elbow 1 and the vector A1 -> A2; written into the
    arrays of ``reuse`` when their shape fits (the same values, the same operations)."""
    # component arrays, not stacked (..., 2) temporaries: this is the hot path of every fit
    # (each line one new array: numpy reuses the temporaries of a chained expression)
    if reuse is None or np.shape(reuse.a1x) != q.shape[:-1]:
        a1x = p.e + p.l11 * np.cos(q[..., 0])
        a1y = p.l11 * np.sin(q[..., 0])
        dx = -p.e + p.l12 * np.cos(q[..., 1]) - a1x
        dy = p.l12 * np.sin(q[..., 1]) - a1y
        return a1x, a1y, dx, dy
    # no new arrays: on this machine fresh memory costs about as much as the arithmetic
    a1x, a1y, dx, dy = reuse.a1x, reuse.a1y, reuse.dx, reuse.dy
    np.cos(q[..., 0], out=a1x)
    a1x *= p.l11
    a1x += p.e
    np.sin(q[..., 0], out=a1y)
    a1y *= p.l11
    np.cos(q[..., 1], out=dx)
    dx *= p.l12
    dx += -p.e
    dx -= a1x
    np.sin(q[..., 1], out=dy)
    dy *= p.l12
    dy -= a1y
    return a1x, a1y, dx, dy


def _forward_parts(q: np.ndarray, p: FiveBarParams, reuse: ForwardTerms | None = None,
                   ) -> tuple[np.ndarray, np.ndarray, ForwardTerms]:
    """End points (..., 2), reach (...,) and the terms of forward() (see ForwardTerms)."""
    q = np.asarray(q, dtype=float)
    a1x, a1y, dx, dy = _elbow_terms(q, p, reuse)
    dist2 = dx * dx + dy * dy
    dist = np.sqrt(dist2)
    positive = dist > 0
    # np.where costs as much as a cos here: only where a distance is 0
    safe = dist if positive.all() else np.where(positive, dist, 1.0)
    # foot point along A1->A2 and height above it, on the right of A1->A2
    along = (p.l21 ** 2 - p.l22 ** 2 + dist2) / (2.0 * safe)
    h2 = p.l21 ** 2 - along * along
    reach_ok = (h2 >= 0) & positive
    h = np.sqrt(np.clip(h2, 0.0, None))
    ux, uy = dx / safe, dy / safe
    # written into the result's columns, kept as the terms' views (no arrays of their own)
    c = np.empty(np.shape(dx) + (2,))
    cx, cy = c[..., 0], c[..., 1]
    np.add(a1x + along * ux, h * uy, out=cx)
    np.subtract(a1y + along * uy, h * ux, out=cy)
    return c, reach_ok, ForwardTerms(a1x, a1y, dx, dy, cx, cy)


def _reach_status(reach_ok: np.ndarray) -> np.ndarray:
    status = np.full(np.shape(reach_ok), UNREACHABLE, dtype=np.int8)
    status[reach_ok] = OK
    return status


def forward(
    q: np.ndarray, p: FiveBarParams = NOMINAL, margin: float = DEFAULT_SINGULARITY_MARGIN,
    classify: bool = True,
) -> KinematicsResult:
    """End point C (..., 2) for absolute joint angles q (..., 2), in the module's assembly mode.

    With ``classify=False`` the singularity measures are skipped (status only tells reach):
    fits evaluate the model many times and check singularities once, on the result.
    """
    c, reach_ok, t = _forward_parts(q, p)
    if not classify:
        return KinematicsResult(c, _reach_status(reach_ok))
    ik, dk = _singularity_of((t.a1x, t.a1y, t.dx, t.dy), c, p)
    return KinematicsResult(c, _classify(reach_ok, ik, dk, margin), {'ik': ik, 'dk': dk})


def forward_terms(q: np.ndarray, p: FiveBarParams = NOMINAL,
                  reuse: ForwardTerms | None = None) -> tuple[KinematicsResult, ForwardTerms]:
    """``forward(q, p, classify=False)`` and its intermediate terms, for the Jacobians at q.

    ``reuse``: terms of an earlier call that the caller gives up; their elbow arrays are
    overwritten when the shape fits (a fit's next evaluation then makes 4 arrays fewer).
    """
    c, reach_ok, terms = _forward_parts(q, p, reuse)
    return KinematicsResult(c, _reach_status(reach_ok)), terms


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
    # The elbows-out solution can put C on the near side of the elbows: that point belongs to the
    # other assembly mode, which this robot never reaches (forward() would give another point).
    a1, a2 = elbows(q, p)
    reach_ok &= _cross(a2 - a1, c - a1) < 0
    ik, dk = singularity_measures(q, c, p)
    return KinematicsResult(q, _classify(reach_ok, ik, dk, margin), {'ik': ik, 'dk': dk})


def _closure_terms(q: np.ndarray, p: FiveBarParams, c: np.ndarray | None,
                   terms: ForwardTerms | None):
    """cos/sin of q, u_i = C - A_i, and the responses w_i of dC to unit right-hand sides.

    Differentiating the closures |C - A_i|^2 = l2i^2 gives u_i . dC = rhs_i; solving the 2x2
    system in closed form, dC = rhs_1 w_1 + rhs_2 w_2. At a direct-kinematics singularity
    (u_1 parallel to u_2) the responses are set to 0 rather than inf. With ``terms``
    (forward_terms at q and p) cos/sin come from the elbows forward computed, (A_i - M_i) / l1i,
    which differs from cos/sin of q by rounding only (~1e-16 relative).
    """
    if terms is None:
        q = np.asarray(q, dtype=float)
        if c is None:
            c = forward(q, p, classify=False).values
        c1, s1 = np.cos(q[..., 0]), np.sin(q[..., 0])
        c2, s2 = np.cos(q[..., 1]), np.sin(q[..., 1])
        u1x = c[..., 0] - (p.e + p.l11 * c1)
        u1y = c[..., 1] - p.l11 * s1
        u2x = c[..., 0] - (-p.e + p.l12 * c2)
        u2y = c[..., 1] - p.l12 * s2
    else:
        t = terms
        u1x, u1y = t.cx - t.a1x, t.cy - t.a1y
        u2x, u2y = u1x - t.dx, u1y - t.dy          # C - A2 = (C - A1) - (A2 - A1)
        c1, s1 = (t.a1x - p.e) / p.l11, t.a1y / p.l11                  # A1 - M1, M1 = (+e, 0)
        c2, s2 = (t.a1x + t.dx + p.e) / p.l12, (t.a1y + t.dy) / p.l12  # M2 = (-e, 0)
    det = u1x * u2y - u1y * u2x
    good = np.abs(det) > 1e-300
    inv_det = 1.0 / det if good.all() else np.where(good, 1.0, 0.0) / np.where(good, det, 1.0)
    w1 = (u2y * inv_det, -u2x * inv_det)
    w2 = (-u1y * inv_det, u1x * inv_det)
    return (c1, s1, c2, s2), (u1x, u1y, u2x, u2y), w1, w2


def jacobian(q: np.ndarray, p: FiveBarParams = NOMINAL, c: np.ndarray | None = None,
             terms: ForwardTerms | None = None) -> np.ndarray:
    """Analytic dC/dq, shape (..., 2, 2), at absolute joint angles q (..., 2).

    ``c``: the end points forward(q, p) when the caller has them already; ``terms``: those of
    forward_terms(q, p) (then q and c are not read again).
    """
    (c1, s1, c2, s2), (u1x, u1y, u2x, u2y), w1, w2 = _closure_terms(q, p, c, terms)
    rho1 = p.l11 * (u1y * c1 - u1x * s1)   # u1 . dA1/dtheta1
    rho2 = p.l12 * (u2y * c2 - u2x * s2)
    out = np.empty(np.shape(u1x) + (2, 2))
    for i in range(2):
        out[..., i, 0] = rho1 * w1[i]
        out[..., i, 1] = rho2 * w2[i]
    return out


#: A right-hand side of param_jacobian_factors: an array (...,), a constant, or None (zero).
Rhs = np.ndarray | float | None


def param_jacobian_factors(
    q: np.ndarray, p: FiveBarParams = NOMINAL, c: np.ndarray | None = None,
    terms: ForwardTerms | None = None,
) -> tuple[list[tuple[Rhs, Rhs]], tuple[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]:
    """``param_jacobian`` in factored form ``(rhs, w1, w2)``: per parameter j of PARAM_NAMES,
    dC/dparam_j = rhs[j][0] * w1 + rhs[j][1] * w2, with w_i the (x, y) components (...,) of the
    response of dC to a unit right-hand side of closure i (see ``_closure_terms``).

    For callers that combine the columns or lay them out themselves (a fit's tied parameters,
    its zero point, its own output array) without the (..., 2, 7) array between. Right-hand
    sides of u_i . dC = u_i . dA_i + l2i dl2i, per parameter: theta_i0 -> u_i . dA_i/dtheta_i;
    e -> (u1x, -u2x) since motor 1 sits at (+e, 0) and motor 2 at (-e, 0); l1i -> u_i . (cos,
    sin); l2i -> l2i. ``c`` and ``terms`` as for ``param_jacobian``.
    """
    (c1, s1, c2, s2), (u1x, u1y, u2x, u2y), w1, w2 = _closure_terms(q, p, c, terms)
    rho1 = p.l11 * (u1y * c1 - u1x * s1)
    rho2 = p.l12 * (u2y * c2 - u2x * s2)
    sig1 = u1x * c1 + u1y * s1
    sig2 = u2x * c2 + u2y * s2
    rhs: list[tuple[Rhs, Rhs]] = [(rho1, None), (None, rho2), (u1x, -u2x), (sig1, None),
                                  (None, sig2), (p.l21, None), (None, p.l22)]
    return rhs, w1, w2


def param_jacobian(q: np.ndarray, p: FiveBarParams = NOMINAL, c: np.ndarray | None = None,
                   terms: ForwardTerms | None = None) -> np.ndarray:
    """Analytic dC/d(PARAM_NAMES), shape (..., 2, 7), at joint angles q = home + dq.

    The home angles enter through q (q_i = theta_i0 + dq_i), so dC/dtheta_i0 = dC/dq_i.
    ``c``: the end points forward(q, p) when the caller has them already; ``terms``: those of
    forward_terms(q, p) (then q and c are not read again). The columns are those of
    ``param_jacobian_factors``.
    """
    rhs, w1, w2 = param_jacobian_factors(q, p, c, terms)
    # built parameter-major (contiguous rows, no temporaries), returned as a (..., 2, 7) view;
    # [k, i, ...] is a view even for one pose (0-d), so ufuncs can write into it
    buf = np.empty((7, 2) + np.shape(w1[0]))
    for k, (r1, r2) in enumerate(rhs):
        for i in range(2):
            combine_factors(r1, r2, w1[i], w2[i], buf[k, i, ...])
    return np.moveaxis(buf, (0, 1), (-1, -2))


def combine_factors(r1: Rhs, r2: Rhs, w1: np.ndarray, w2: np.ndarray, out: np.ndarray,
                    ) -> np.ndarray:
    """``out`` = r1 * w1 + r2 * w2 (one component of a ``param_jacobian_factors`` column; None
    terms left out, not both None), written into ``out``."""
    if r1 is None:
        assert r2 is not None
        return np.multiply(r2, w2, out=out)
    np.multiply(r1, w1, out=out)
    if r2 is not None:
        out += r2 * w2
    return out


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


def grid(n: int, half_width: float,
         center: Sequence[float] | np.ndarray | None = None) -> np.ndarray:
    """Square n x n grid of points (n*n, 2), +-half_width around center (default nominal home)."""
    c = home_point(NOMINAL) if center is None else center
    s = np.linspace(-half_width, half_width, n) if n > 1 else np.zeros(1)
    xx, yy = np.meshgrid(c[0] + s, c[1] + s)
    return np.column_stack([xx.ravel(), yy.ravel()])
