"""The shared five-bar model (fivebar_interfaces_py.model.kinematics): FK/IK, branches,
Jacobians."""

import numpy as np
import pytest

from fivebar_interfaces_py.model import kinematics as k

HOME_POINT = np.array([0.0, 0.1162067])  # m, REFERENCE.md (0, 116.2067) mm
PAPER_SIM = k.FiveBarParams(np.radians(40.0), np.radians(140.0), 0.02497, 0.07003, 0.07003,
                            0.09997, 0.09997)
EXTENDED = k.FiveBarParams(np.radians(40.0), np.radians(140.0), 0.02497, 0.07005, 0.06996,
                           0.09995, 0.10004)


@pytest.mark.parametrize('p', [k.NOMINAL, PAPER_SIM, EXTENDED], ids=['nominal', 'sim', 'ext'])
def test_forward_of_inverse_is_identity_over_the_workspace(p):
    pts = k.grid(41, 0.035, k.home_point(p))
    inv = k.inverse(pts, p)
    assert np.all(inv.ok)
    fwd = k.forward(inv.values, p)
    assert np.all(fwd.ok)
    assert np.max(np.abs(fwd.values - pts)) < 1e-12


def test_inverse_of_forward_is_identity_in_joint_space():
    rng = np.random.default_rng(3)
    q = k.NOMINAL.home + rng.uniform(-0.3, 0.3, size=(500, 2))
    fwd = k.forward(q)
    back = k.inverse(fwd.values[fwd.ok])
    assert np.max(np.abs(back.values - q[fwd.ok])) < 1e-10


def test_home_point_and_exact_home_angles():
    c = k.home_point()
    assert np.allclose(c, HOME_POINT, atol=1e-7)
    q = k.inverse(c).values
    # REFERENCE.md's nominal home, 45 / 135 deg, is what kinematics.NOMINAL holds
    assert np.max(np.abs(q - np.radians([45.0, 135.0]))) < 1e-14
    assert np.max(np.abs(q - k.NOMINAL.home)) < 1e-14
    assert np.allclose(np.degrees(k.inverse(HOME_POINT).values), [45.0, 135.0], atol=1e-4)


def _other_branch(c: np.ndarray, p: k.FiveBarParams) -> np.ndarray:
    """The paper's eq. (6) with the other sign choice (elbows in)."""
    out = []
    for m, a, b, sign in (((p.e, 0.0), p.l11, p.l21, +1.0), ((-p.e, 0.0), p.l12, p.l22, -1.0)):
        d = c - np.array(m)
        r = np.hypot(*d)
        alpha = np.arccos((a * a + r * r - b * b) / (2 * a * r))
        out.append(np.arctan2(d[1], d[0]) + sign * alpha)
    return np.array(out)


def test_we_are_not_on_the_other_branch_of_eq6():
    other = np.degrees(_other_branch(k.home_point(), k.NOMINAL))
    assert np.allclose(other, [159.3, 20.7], atol=0.05)
    ours = np.degrees(k.inverse(k.home_point()).values)
    assert np.all(np.abs(ours - other) > 90.0)
    # working mode: elbow 1 right of motor 1 -> C, elbow 2 left of motor 2 -> C
    a1, a2 = k.elbows(k.inverse(k.home_point()).values)
    c = k.home_point()
    cross = lambda u, v: u[0] * v[1] - u[1] * v[0]  # noqa: E731
    assert cross(c - [k.NOMINAL.e, 0], a1 - [k.NOMINAL.e, 0]) < 0
    assert cross(c - [-k.NOMINAL.e, 0], a2 - [-k.NOMINAL.e, 0]) > 0


@pytest.mark.parametrize('p', [k.NOMINAL, EXTENDED], ids=['nominal', 'ext'])
def test_jacobian_against_finite_differences(p):
    q = k.inverse(k.grid(5, 0.025, k.home_point(p)), p).values
    h = 1e-7
    fd = np.stack([(k.forward(q + h * np.eye(2)[j], p).values
                    - k.forward(q - h * np.eye(2)[j], p).values) / (2 * h)
                   for j in range(2)], axis=-1)
    assert np.max(np.abs(k.jacobian(q, p) - fd)) < 1e-7


@pytest.mark.parametrize('p', [k.NOMINAL, EXTENDED], ids=['nominal', 'ext'])
def test_param_jacobian_against_finite_differences(p):
    dq = k.inverse(k.grid(5, 0.025, k.home_point(p)), p).values - p.home
    h = 1e-7
    x0 = p.vector()
    cols = []
    for j in range(len(k.PARAM_NAMES)):
        hi = k.FiveBarParams.from_vector(x0 + h * np.eye(7)[j])
        lo = k.FiveBarParams.from_vector(x0 - h * np.eye(7)[j])
        cols.append((k.forward(hi.home + dq, hi).values - k.forward(lo.home + dq, lo).values)
                    / (2 * h))
    fd = np.stack(cols, axis=-1)
    assert np.max(np.abs(k.param_jacobian(p.home + dq, p) - fd)) < 1e-7


@pytest.mark.parametrize('p', [k.NOMINAL, EXTENDED], ids=['nominal', 'ext'])
def test_jacobians_from_forward_terms_equal_those_from_the_angles_also_when_reused(p):
    rng = np.random.default_rng(5)
    qa = p.home + rng.uniform(-0.3, 0.3, size=(200, 2))
    qb = p.home + rng.uniform(-0.3, 0.3, size=(200, 2))
    res_a, terms_a = k.forward_terms(qa, p)
    fwd_a = k.forward(qa, p, classify=False)
    assert np.array_equal(res_a.values, fwd_a.values)
    assert np.array_equal(res_a.status, fwd_a.status)
    # the next evaluation writes into the last one's arrays: the same values as a fresh call
    elbow = terms_a.a1x
    res_b, terms_b = k.forward_terms(qb, p, reuse=terms_a)
    assert terms_b.a1x is elbow
    assert np.array_equal(res_b.values, k.forward(qb, p, classify=False).values)
    for q, res, terms in ((qb, res_b, terms_b), (qb[7], *k.forward_terms(qb[7], p))):
        for fn in (k.param_jacobian, k.jacobian):
            ref = fn(q, p)
            assert np.allclose(fn(q, p, res.values, terms=terms), ref, rtol=0,
                               atol=1e-14 * np.max(np.abs(ref)))
            assert np.array_equal(fn(q, p, res.values), ref)


def test_out_of_reach_and_singular_points_are_reported_never_nan():
    m1 = np.array([k.NOMINAL.e, 0.0])
    reach = k.NOMINAL.l11 + k.NOMINAL.l21
    direction = np.array([np.cos(1.75), np.sin(1.75)])  # leg 2 can still reach there
    pts = np.array([
        [0.0, 0.3],                          # far out of reach
        [0.0, 0.0],                          # between the motors
        m1,                                  # on motor 1's axis
        m1 + (reach - 1e-6) * direction,     # leg 1 nearly stretched out
        [0.0, 0.1162067],                    # home: fine
    ])
    res = k.inverse(pts)
    assert np.all(np.isfinite(res.values))
    assert res.status[0] == k.UNREACHABLE
    assert res.status[2] == k.UNREACHABLE
    assert res.status[3] == k.NEAR_IK_SINGULARITY
    assert res.status[4] == k.OK
    assert len(k.check_points(pts)) == 4
    # direct-kinematics singularity: the elbows meet, the distal links are aligned
    y = np.sqrt(k.NOMINAL.l11 ** 2 - k.NOMINAL.e ** 2)
    meet = np.array([np.arctan2(y, -k.NOMINAL.e), np.arctan2(y, k.NOMINAL.e)])
    q = np.stack([meet, meet + [0.01, -0.01], meet + [0.3, -0.3], k.NOMINAL.home])
    fwd = k.forward(q)
    assert np.all(np.isfinite(fwd.values))
    assert list(fwd.status[:2]) == [k.NEAR_DK_SINGULARITY] * 2
    assert fwd.status[3] == k.OK
    # elbows too far apart to assemble (motor axes 0.4 m apart)
    apart = k.forward(np.array([0.0, np.pi]), k.FiveBarParams(e=0.2))
    assert apart.status == k.UNREACHABLE and np.all(np.isfinite(apart.values))
    bad_q = np.array([meet, [0.0, 0.0], [-1.0, 4.0]])
    assert np.all(np.isfinite(k.jacobian(bad_q)))
    assert np.all(np.isfinite(k.param_jacobian(bad_q)))


def test_leg_singularity_of_joint_angles_is_reported():
    # motor 1 at -20 deg, motor 2 at 200 deg: legs nearly folded against the distal links
    fwd = k.forward(np.radians([-20.0, 200.0]))
    assert fwd.status == k.NEAR_IK_SINGULARITY and np.all(np.isfinite(fwd.values))


def test_vectorised_shapes():
    pts = k.grid(12, 0.02).reshape(3, 4, 12, 2)
    inv = k.inverse(pts)
    assert inv.values.shape == (3, 4, 12, 2) and inv.status.shape == (3, 4, 12)
    fwd = k.forward(inv.values)
    assert fwd.values.shape == pts.shape
    assert k.jacobian(inv.values).shape == (3, 4, 12, 2, 2)
    assert k.param_jacobian(inv.values).shape == (3, 4, 12, 2, 7)
    ik, dk = k.singularity_measures(inv.values, pts)
    assert ik.shape == dk.shape == (3, 4, 12)
    single = k.forward(k.NOMINAL.home)
    assert single.values.shape == (2,) and single.status.shape == ()
