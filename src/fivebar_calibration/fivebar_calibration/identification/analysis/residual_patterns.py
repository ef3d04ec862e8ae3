"""What the residuals of a fit suggest: the likely unmodelled cause, with evidence.

When the chi-square test says a model leaves more than the noise (``statistics``), the
residuals r_i = m_i - h_i (N, 2) of the fit still carry the signature of what the model lacks.
Each candidate cause is a small basis of reading fields (2N columns, the shape a unit of the
cause gives the readings), built from what the sweep knows: the joint angles q_i = home + dq_i,
the joint Jacobian J_i = dC/dq at q_i, the order (or time) of measurement, the direction each
joint last moved in on its way to the point, the readings themselves:

* ``direction`` (backlash, joint or pin clearance): J_i[:, j] s_ij per joint, s_ij = +-1 the
  sign of joint j's last motion before point i (a joint lags by b_j/2 on the side it came
  from: dC = -J_j s_j b_j/2), and u_i, the unit direction C last moved in (the pin trails by
  c: dC = -c u_i). Estimates: b_j = -2 coef (rad), c = -coef (m).
* ``once_per_revolution`` (encoder eccentricity): J_i[:, j] sin q_ij, J_i[:, j] cos q_ij per
  joint (the motor stands at -e sin(q + phi) from where the encoder says). Estimate: the
  amplitude e_j (rad).
* ``time`` (thermal growth, sensor drift): t_i e_x, t_i e_y (each beam drifting) and t_i C_i
  (all lengths growing, the end point scaled about the base origin), t = the reading's time
  when the sweep has one, else its order of measurement (one unit a point).
* ``beam_scale`` (cosine error of a misaligned beam, a scale error): h_ix e_x, h_iy e_y, the
  model's reading along each beam (the distance from the sensor's zero; not the measured one,
  which holds the residual itself). Estimate: the scale - 1 of each beam (a cosine error a
  gives -(1 - cos a)). A scale common to both beams is a length scale the fit absorbs.
* ``larger_set`` (geometry the fitted set lacks): the columns of the Jacobian of the larger
  registered parameter sets (``param_sets``: home < home+lengths < extended) at the identified
  parameters. Which of them the data support is a sequence of nested-model F tests: each
  larger set's extra columns given the one before (and the other causes detected), every test
  against the residuals of the largest; the set named is the largest whose step is
  significant (p < ``ALPHA``, at least ``MIN_SHARE``), so symmetric length errors on a home fit
  name home+lengths, not extended. Estimates: the values of the parameters that set adds, as
  fitting it would find them to first order (one Gauss-Newton step from the fit, no offset of
  the zero point: the larger model predicts the zero point), each with its standard deviation.
* ``outlier`` (one reading far off the rest: a point measured wrong): a reading field that is
  the unit vectors of one point's two readings. Its test is the F test of that point alone
  (its residual over 1 - its leverage, the studentized deletion residual), the point with the
  smallest p taken, p multiplied by the number of points tested (Bonferroni: on noise it fires
  with probability ``ALPHA`` per sweep); up to ``MAX_OUTLIERS`` points. Estimate: each point's
  reading offset (m, the norm of the two).

Every basis is taken orthogonal to the fit's own Jacobian first (what the fit absorbed cannot
show in its residuals) and, in displacement mode, to a constant offset of the readings (the
zero point's own error, from whatever cause, offsets every reading alike), all in units of the
reading noise when the sweep gives it. Then a forward selection: the cause whose basis explains
the largest significant part of the residual sum of squares is taken first (the smallest p; on
a tie, as when both underflow, the larger share per degree of freedom), the next one given the
first, and so on; a cause is *detected* when its F-test against the rest of the residuals
has p < ``ALPHA`` and it explains at least ``MIN_SHARE`` of the residual variance. ``share`` is
that fraction (the evidence), ``alone`` the fraction the basis explains by itself. On residuals
that are noise each test fires with probability ``ALPHA``. An analysis that finds nothing says
so (the cause is then unknown: no larger set is suggested on a guess).

``mode_mismatch`` is the check before any fit that the readings are what the mode says: the
nominal model's error under the declared mode far above its error under the other one
(``MODE_RATIO`` x, and over ``MODE_MIN_ERROR``: a displacement read as an absolute position is
off by about the distance of the zero point from the sensor's origin, 116 mm on the paper's
robot) names the mode the readings look like.

Pure numpy/scipy; the messages name no interface's flags: ``remedy`` is a key
(``REMEDIES``) each interface phrases with its own parameters.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np
from scipy import special

from fivebar_calibration.identification import model_fit as mf
from fivebar_calibration.identification import param_sets as ps
from fivebar_interfaces_py.model import kinematics as kin
from fivebar_interfaces_py.model import measurement as meas_eq

#: Significance of each cause's F-test, and the least fraction of the residual variance a
#: cause must explain to be named.
ALPHA = 1e-3
MIN_SHARE = 0.05
#: Fewest degrees of freedom the residuals must keep beyond the fit and every basis.
MIN_DOF = 10
#: The parameter set whose extra columns make the ``larger_set`` basis of a fit of a set that
#: is not registered (a registered set's larger sets come from ``param_sets``).
LARGEST_SET = 'extended'
#: Most points the outlier test names (more than a few points off is a pattern, not outliers).
MAX_OUTLIERS = 3
#: The mode check: the nominal model's mean error under the declared mode must exceed this (m)
#: and ``MODE_RATIO`` times its error under the other mode for the mode to be called wrong.
MODE_MIN_ERROR = 0.01
MODE_RATIO = 5.0

DIRECTION, REVOLUTION, TIME, SCALE, LARGER, OUTLIER = (
    'direction', 'once_per_revolution', 'time', 'beam_scale', 'larger_set', 'outlier')
CAUSES = {
    DIRECTION: 'direction-dependent error (backlash, joint or pin clearance)',
    REVOLUTION: 'once-per-revolution error in a joint angle (encoder eccentricity)',
    TIME: 'error growing with time (thermal growth, sensor drift)',
    SCALE: 'error proportional to the distance from the sensor zero along a beam (beam '
           'cosine error, scale)',
    LARGER: 'geometry the fitted parameter set lacks (what a larger parameter set frees)',
    OUTLIER: 'single readings far off the rest (a point measured wrong: a bumped mirror, '
             'a beam interrupted, a reading taken in motion)',
}
#: remedy key of each cause, and a flag-free sentence for it.
REMEDY_OF = {DIRECTION: 'unidirectional_approach', REVOLUTION: 'encoder', TIME: 'drift_removal',
             SCALE: 'beam_alignment', LARGER: 'param_set', OUTLIER: 'remeasure'}
REMEDIES = {
    'unidirectional_approach': 'approach every point from the same joint direction '
                               '(unidirectional approach); no parameter set models it',
    'encoder': 'no parameter set models it: re-centre the encoder disc or read it with two '
               'heads',
    'drift_removal': 'repeated passes with the drift measured at a reference point and '
                     'removed; a shorter run',
    'beam_alignment': 'align each beam with its axis of travel; no parameter set fits a '
                      'per-beam scale',
    'param_set': 'identify the larger parameter set',
    'remeasure': 're-measure the point(s), or identify with a robust loss that down-weights '
                 'them; no parameter set models a reading gone wrong',
}

#: Units of the estimates (time counted in points measured, as ``for_sweep`` counts it); the
#: larger set's parameters take theirs from ``param_sets``, an outlier's offset is in m.
UNITS = {'b1': ' rad', 'b2': ' rad', 'c': ' m', 'e1': ' rad', 'e2': ' rad', 'drift_x': ' m/point',
         'drift_y': ' m/point', 'growth': ' /point', 'rotation': ' rad',
         **{n: f' {p.unit}' for n, p in ps.PARAMETERS.items()}}


def _unit(key: str) -> str:
    return UNITS.get(key, ' m' if key.startswith('point ') else '')


def _value_text(key: str, value: float, sd: float | None) -> str:
    """'name value ± sd unit', the value with as many digits as its uncertainty asks."""
    if sd is None or not np.isfinite(sd) or sd <= 0:
        return f'{key} {value:.2g}{_unit(key)}'
    lead = int(np.floor(np.log10(abs(value)))) if value else int(np.floor(np.log10(sd)))
    digits = min(max(2, lead - int(np.floor(np.log10(sd))) + 2), 9)
    return f'{key} {value:.{digits}g} ± {sd:.1g}{_unit(key)}'


@dataclass
class Cause:
    """One candidate cause: how much of the residuals its pattern explains."""

    name: str
    cause: str
    alone: float               # fraction of the residual variance its basis explains alone
    share: float = 0.0         # fraction explained given the causes selected before it
    p_value: float = 1.0       # F-test of that share against the rest of the residuals
    detected: bool = False
    estimates: dict[str, float] = field(default_factory=dict)   # SI, see the docstring
    remedy: str = ''
    remedy_text: str = ''
    uncertainty: dict[str, float] = field(default_factory=dict)  # 1 sd of the estimates, SI
    param_set: str | None = None   # larger_set: the set the nested tests name
    steps: list[dict] = field(default_factory=list)   # larger_set: each nested test
    points: list[int] = field(default_factory=list)   # outlier: the points named

    def to_dict(self) -> dict:
        return asdict(self)

    def evidence(self) -> str:
        """A flag-free phrase: the cause, its share of the residual variance, its estimates
        (with their standard deviations where known), the nested tests of a larger set."""
        est = ', '.join(_value_text(k, v, self.uncertainty.get(k))
                        for k, v in self.estimates.items())
        nested = ', '.join(f'{st["param_set"]} {"+" if i else ""}{st["share"]:.1%} '
                           f'(p = {st["p_value"]:.2g})' for i, st in enumerate(self.steps))
        return (f'{self.cause}: {self.share:.1%} of the residual variance (alone '
                f'{self.alone:.1%}, p = {self.p_value:.2g}' + (f'; {est}' if est else '')
                + (f'; nested F tests: {nested}' if len(self.steps) > 1 else '') + ')')


@dataclass
class Analysis:
    """Every candidate (detected ones first, in the order selected)."""

    available: bool
    causes: list[Cause] = field(default_factory=list)
    explained: float = 0.0          # fraction explained by the detected causes together
    message: str = ''

    @property
    def detected(self) -> list[Cause]:
        return [c for c in self.causes if c.detected]

    def to_dict(self) -> dict:
        return {'available': self.available, 'explained': self.explained,
                'message': self.message, 'causes': [c.to_dict() for c in self.causes]}


# --------------------------------------------------------------------------- what the sweep knows

def motion_directions(dq: np.ndarray, start: np.ndarray | None = None,
                      tol: float = 1e-9) -> np.ndarray:
    """(N, 2) sign of each joint's last motion on the way to each point, visited in row order
    from ``start`` (the zero point; default the first point); 0 before a joint first moves."""
    dq = np.asarray(dq, dtype=float).reshape(-1, 2)
    prev = dq[0] if start is None else np.asarray(start, dtype=float)
    last, out = np.zeros(2), np.zeros_like(dq)
    for i, q in enumerate(dq):
        step = q - prev
        moved = np.abs(step) > tol
        last = np.where(moved, np.sign(step), last)
        out[i], prev = last, q
    return out


def _basis_fields(q: np.ndarray, jac: np.ndarray, c: np.ndarray, dq: np.ndarray,
                  h: np.ndarray, t: np.ndarray, directions: np.ndarray,
                  rot: np.ndarray) -> dict[str, tuple[list[str], list[np.ndarray]]]:
    """name -> (column labels, reading fields (N, 2) in the sensor frame), base frame -> rot."""
    step = np.diff(np.vstack([dq[:1], dq]), axis=0)
    move = np.einsum('nij,nj->ni', jac, step)
    norm = np.linalg.norm(move, axis=1, keepdims=True)
    last = np.zeros_like(move)
    for i in range(move.shape[0]):   # the pin keeps its side while C does not move
        last[i] = move[i] / norm[i] if norm[i] > 0 else (last[i - 1] if i else 0.0)
    ex, ey = np.zeros_like(c), np.zeros_like(c)
    ex[:, 0], ey[:, 1] = 1.0, 1.0
    j1, j2 = jac[:, :, 0], jac[:, :, 1]
    base = {
        DIRECTION: (['b1', 'b2', 'c'], [-0.5 * j1 * directions[:, :1],
                                        -0.5 * j2 * directions[:, 1:], -last]),
        REVOLUTION: (['e1_sin', 'e1_cos', 'e2_sin', 'e2_cos'],
                     [-j1 * np.sin(q[:, :1]), -j1 * np.cos(q[:, :1]),
                      -j2 * np.sin(q[:, 1:]), -j2 * np.cos(q[:, 1:])]),
        TIME: (['drift_x', 'drift_y', 'growth'], [ex * t[:, None], ey * t[:, None],
                                                  c * t[:, None]]),
    }
    out = {k: (lab, [f @ rot for f in fields]) for k, (lab, fields) in base.items()}
    out[SCALE] = (['scale_x', 'scale_y'], [h * ex, h * ey])   # already the sensor frame
    return out


def larger_sets(free) -> list[str]:
    """The registered parameter sets larger than the fit's ``free`` (a set name or names),
    smallest first: the registry's chain of ``larger`` sets, or the largest set alone for a
    fit of an unregistered set."""
    name = free if isinstance(free, str) else ps.named(mf.free_names(free))
    if name is None:
        return [] if set(mf.free_names(free)) >= set(ps.get(LARGEST_SET).free) else \
            [LARGEST_SET]
    chain, pset = [], ps.get(name)
    while pset.larger:
        chain.append(pset.larger)
        pset = ps.get(pset.larger)
    return chain


# --------------------------------------------------------------------------- the analysis

def _orth(m: np.ndarray, rtol: float = 1e-8) -> np.ndarray:
    """An orthonormal basis of the columns of m (rank by singular values)."""
    if m.shape[1] == 0:
        return m
    u, s, _ = np.linalg.svd(m, full_matrices=False)
    return u[:, s > rtol * max(float(s[0]), 1e-300)]


def _project_out(b: np.ndarray, qa: np.ndarray) -> np.ndarray:
    return b - qa @ (qa.T @ b)


def _f_test(gain: float, df1: int, rest: float, df2: int) -> float:
    """p of an F test: the gain of df1 columns against the rest of df2 degrees of freedom."""
    return float(special.fdtrc(df1, df2, (gain / df1) / (max(rest, 1e-300) / df2)))   # f.sf


@dataclass
class _Pick:
    """One step of the forward selection: the cause, its share and p, the columns it added
    (orthonormal, orthogonal to the ones before) and, for an outlier, its row."""

    name: str
    share: float
    p: float
    cols: np.ndarray
    point: int | None = None


def _point_candidate(r: np.ndarray, qa: np.ndarray, sel: np.ndarray, dof0: int, total: float,
                     skip: set[int]) -> tuple[float, float, int] | None:
    """(gain, Bonferroni p, row) of the single point whose two readings explain the most of
    the residuals left by ``sel``: gain_i = r_i^T (I - H_ii)^-1 r_i with H the hat matrix of
    the fit and the causes chosen (the studentized deletion residual), tested with 2 and the
    rest's degrees of freedom, p multiplied by the number of points tested; None when none
    can be tested."""
    n = r.size // 2
    q = np.hstack([qa, sel]).reshape(n, 2, -1)
    left = (r - sel @ (sel.T @ r)).reshape(n, 2)
    m = np.eye(2)[None] - np.einsum('nik,njk->nij', q, q)
    ok = np.linalg.det(m) > 1e-6   # a point the fit alone determines cannot be tested
    ok[list(skip)] = False
    df2 = dof0 - sel.shape[1] - 2
    if not ok.any() or df2 < 1:
        return None
    gain = np.full(n, -np.inf)
    gain[ok] = np.einsum('ni,ni->n', left[ok], np.linalg.solve(m[ok], left[ok][..., None])[..., 0])
    i = int(np.argmax(gain))
    ss_sel = float(np.sum((sel.T @ r) ** 2))
    p = min(1.0, _f_test(float(gain[i]), 2, total - ss_sel - float(gain[i]), df2)
            * int(ok.sum()))
    return float(gain[i]), p, i


def _select(r: np.ndarray, dof0: int, bases: dict[str, np.ndarray], alpha: float,
            min_share: float, qa: np.ndarray, outliers: bool = True,
            ) -> tuple[list[_Pick], np.ndarray]:
    """Forward selection: the detected causes (an outlier once per point) and their basis."""
    total = float(r @ r)
    chosen: list[_Pick] = []
    sel = np.zeros((r.size, 0))
    while True:
        ss_sel = float(np.sum((sel.T @ r) ** 2))
        cands: list[tuple[float, float, str, float, np.ndarray, int | None]] = []
        for name, b in bases.items():
            if any(name == c.name for c in chosen):
                continue
            u = _orth(np.hstack([sel, b]))
            df1, df2 = u.shape[1] - sel.shape[1], dof0 - u.shape[1]
            if df1 < 1 or df2 < 1:
                continue
            gain = float(np.sum((u.T @ r) ** 2)) - ss_sel
            cands.append((_f_test(gain, df1, total - ss_sel - gain, df2), -gain / df1,
                          name, gain, u, None))
        picked = {c.point for c in chosen if c.point is not None}
        if outliers and len(picked) < MAX_OUTLIERS:
            pc = _point_candidate(r, qa, sel, dof0, total, picked)
            if pc is not None:
                gain, p, i = pc
                e = np.zeros((r.size, 2))
                e[2 * i, 0] = e[2 * i + 1, 1] = 1.0
                u = _orth(np.hstack([sel, _project_out(e, qa)]))
                cands.append((p, -gain / 2, OUTLIER, gain, u, i))
        if not cands:
            return chosen, sel
        p, _, name, gain, u, point = min(cands, key=lambda c: (c[0], c[1]))
        if p >= alpha or gain / total < min_share:
            return chosen, sel
        chosen.append(_Pick(name, gain / total, p, u[:, sel.shape[1]:], point))
        sel = u


def _nested(r: np.ndarray, dof0: int, others: np.ndarray, chain: list[str],
            chain_bases: dict[str, np.ndarray], alpha: float,
            min_share: float) -> tuple[int, list[dict], float, float, np.ndarray]:
    """The nested-model F tests of the larger sets (smallest first, each basis holding the
    ones before it) given the other causes' columns ``others``: (index of the set named,
    the tests, its share and p given ``others``, its columns)."""
    total = float(r @ r)
    us = [others] + [_orth(np.hstack([others, chain_bases[k]])) for k in chain]
    ss = [float(np.sum((u.T @ r) ** 2)) for u in us]
    rest, df2 = total - ss[-1], dof0 - us[-1].shape[1]
    steps, named = [], len(chain) - 1
    for k, name in enumerate(chain):
        df1 = us[k + 1].shape[1] - us[k].shape[1]
        gain = ss[k + 1] - ss[k]
        p = _f_test(gain, df1, rest, df2) if df1 > 0 and df2 > 0 else 1.0
        steps.append({'param_set': name, 'share': gain / total, 'p_value': p,
                      'columns': int(df1),
                      'significant': bool(p < alpha and gain / total >= min_share)})
    sig = [k for k, st in enumerate(steps) if st['significant']]
    named = sig[-1] if sig else named
    u = us[named + 1]
    gain = ss[named + 1] - ss[0]
    df1 = u.shape[1] - others.shape[1]
    p = _f_test(gain, df1, total - ss[named + 1], dof0 - u.shape[1]) if df1 > 0 else 1.0
    return named, steps, gain / total, p, u[:, others.shape[1]:]


def analyse(resid: np.ndarray, dq: np.ndarray, params: kin.FiveBarParams, *, mode: str,
            free, zero_dq=(0.0, 0.0), rotation: float = 0.0, sigma: np.ndarray | None = None,
            times: np.ndarray | None = None,
            directions: np.ndarray | None = None, alpha: float = ALPHA,
            min_share: float = MIN_SHARE, point_labels=None) -> Analysis:
    """The candidate causes of the residuals ``resid`` (N, 2, m, measured minus model) of a fit
    of the parameter set (or names) ``free`` that identified ``params`` (and ``rotation``) from
    readings at joint increments ``dq`` (N, 2) rad, in row order of measurement. ``sigma`` (N,
    2) m: the readings' noise (the fit's weights); ``times`` (N,) s (default: the order);
    ``directions`` (N, 2) +-1 (default: from the order, ``motion_directions`` from
    ``zero_dq``); ``point_labels`` (N,): how an outlier's point is named (default its row)."""
    r2 = np.asarray(resid, dtype=float).reshape(-1, 2)
    dq = np.asarray(dq, dtype=float).reshape(-1, 2)
    n = r2.shape[0]
    zero_dq = np.asarray(zero_dq, dtype=float)
    prob = mf.make_problem(dq, np.zeros_like(dq), mode=mode, nominal=params, free=free,
                           zero_dq=zero_dq, rotation=rotation)
    a_fit = mf.model_jacobian(prob.x0, prob).reshape(2 * n, -1)
    offsets = np.tile(np.eye(2), (n, 1)) if mode == meas_eq.DISPLACEMENT else np.zeros((2 * n, 0))
    a = np.hstack([a_fit, offsets])   # the zero point's own error offsets every reading
    t = np.arange(n, dtype=float) if times is None else np.asarray(times, dtype=float)
    d = motion_directions(dq, zero_dq) if directions is None else np.asarray(directions, float)
    labels, raw = _raw_bases(prob, params, dq, t - t[0], d, rotation)
    chain = larger_sets(free)
    set_jac = {}
    for name in chain:
        big = prob.with_free(mf.free_names(name))
        set_jac[name] = (mf.model_jacobian(big.x0, big).reshape(2 * n, -1), big.names,
                         big.x0)
    if chain:
        raw[LARGER] = set_jac[chain[-1]][0]
    w = 1.0 / np.asarray(sigma, dtype=float).ravel() if sigma is not None else np.ones(2 * n)
    r, qa = r2.ravel() * w, _orth(a * w[:, None])
    r = _project_out(r[:, None], qa)[:, 0]
    dof0 = 2 * n - qa.shape[1]
    bases = {k: _orth(_project_out(b * w[:, None], qa)) for k, b in raw.items()}
    total = float(r @ r)
    if dof0 - sum(b.shape[1] for b in bases.values()) < MIN_DOF or total <= 0:
        return Analysis(False, message=f'{n} points leave too few degrees of freedom for the '
                                       'residual-pattern analysis')
    picks, _ = _select(r, dof0, {k: b for k, b in bases.items() if b.shape[1]}, alpha,
                       min_share, qa)
    by_name = {k: Cause(k, CAUSES[k], float(np.sum((b.T @ r) ** 2)) / total if b.shape[1]
                        else 0.0, remedy=REMEDY_OF[k], remedy_text=REMEDIES[REMEDY_OF[k]])
               for k, b in bases.items()}
    _outlier_cause(picks, r, qa, point_labels, raw, labels, by_name)
    order: list[str] = []
    for pk in picks:
        cs = by_name[pk.name]
        if pk.name == OUTLIER and cs.detected:   # one more point of the same cause
            cs.share += pk.share
            cs.p_value = max(cs.p_value, pk.p)
            continue
        cs.share, cs.p_value, cs.detected = pk.share, pk.p, True
        order.append(pk.name)
    cols: dict[str, list[np.ndarray]] = {pk.name: [] for pk in picks}
    for pk in picks:
        cols[pk.name].append(pk.cols)
    named_set = None
    if LARGER in cols:   # which larger set: the nested tests, given the other causes
        chain_bases = {k: _orth(_project_out(set_jac[k][0] * w[:, None], qa)) for k in chain}
        named_set = _name_larger(by_name[LARGER], r, dof0, cols, chain, chain_bases, alpha,
                                 min_share)
        by_name[LARGER].cause = _larger_text(free, prob.names, named_set,
                                             set_jac[named_set][1])
    detected = [by_name[k] for k in order]
    everything = _orth(np.hstack([np.zeros((2 * n, 0))] + [c for v in cols.values() for c in v]))
    explained = float(np.sum((everything.T @ r) ** 2)) / total if picks else 0.0
    _estimate(detected, raw, labels, (a_fit, prob.names, prob.x0), offsets, w, r2.ravel(),
              set_jac[named_set] if named_set else None)
    rest = [k for k in by_name if k not in order]
    return Analysis(True, detected + [by_name[k] for k in rest], explained,
                    'no pattern explains the residuals' if not picks else
                    '; '.join(cs.evidence() for cs in detected))


def _raw_bases(prob: mf.FitProblem, params: kin.FiveBarParams, dq: np.ndarray, t: np.ndarray,
               d: np.ndarray, rotation: float,
               ) -> tuple[dict[str, list[str]], dict[str, np.ndarray]]:
    """(column labels, reading fields (2N, k) SI) of the causes outside the parameter sets."""
    q = dq + params.home
    c = kin.forward(q, params, classify=False).values
    jac = kin.jacobian(q, params, c)
    fields = _basis_fields(q, jac, c, dq, mf.predict(prob.x0, prob), t, d,
                           meas_eq.rotation_matrix(rotation))
    labels = {k: lab for k, (lab, _) in fields.items()}
    raw = {k: np.column_stack([f.ravel() for f in fl]) for k, (_, fl) in fields.items()}
    return labels, raw


def _outlier_cause(picks: list[_Pick], r: np.ndarray, qa: np.ndarray, point_labels,
                   raw: dict[str, np.ndarray], labels: dict[str, list[str]],
                   by_name: dict[str, Cause]) -> None:
    """The outlier cause of the points the selection picked (its basis and labels added to
    ``raw`` and ``labels``), none when it picked none."""
    points = [pk.point for pk in picks if pk.point is not None]
    if not points:
        return
    n = r.size // 2
    e = np.zeros((2 * n, 2 * len(points)))
    for j, row in enumerate(points):
        e[2 * row, 2 * j] = e[2 * row + 1, 2 * j + 1] = 1.0
    raw[OUTLIER] = e
    ub = _orth(_project_out(e, qa))
    out = Cause(OUTLIER, CAUSES[OUTLIER], float(np.sum((ub.T @ r) ** 2)) / float(r @ r),
                remedy=REMEDY_OF[OUTLIER], remedy_text=REMEDIES[REMEDY_OF[OUTLIER]])
    lab = np.arange(n) if point_labels is None else np.asarray(point_labels)
    out.points = [int(lab[row]) for row in points]
    labels[OUTLIER] = [f'point {p}{ax}' for p in out.points for ax in ('x', 'y')]
    by_name[OUTLIER] = out


def _name_larger(lc: Cause, r: np.ndarray, dof0: int, cols: dict[str, list[np.ndarray]],
                 chain: list[str], chain_bases: dict[str, np.ndarray], alpha: float,
                 min_share: float) -> str:
    """The larger set the nested tests name (given the other causes detected), written into
    the ``larger_set`` cause ``lc`` (share, p, tests, alone) and its columns into ``cols``."""
    others = _orth(np.hstack([np.zeros((r.size, 0))] + [c for k, v in cols.items()
                                                         if k != LARGER for c in v]))
    k_named, steps, share, p, ucols = _nested(r, dof0, others, chain, chain_bases, alpha,
                                              min_share)
    named = chain[k_named]
    lc.share, lc.p_value, lc.steps, lc.param_set = share, p, steps, named
    lc.alone = float(np.sum((chain_bases[named].T @ r) ** 2)) / float(r @ r)
    cols[LARGER] = [ucols]
    return named


def _larger_text(free, fit_names, named: str, set_names) -> str:
    """What the larger set ``named`` adds to the fit, for people."""
    fit = free if isinstance(free, str) else (ps.named(fit_names) or ', '.join(fit_names))
    extra = [nm for nm in set_names if nm not in fit_names]
    return f'geometry the {fit} model lacks: {", ".join(extra)} (what parameter set {named} frees)'


def _estimate(detected: list[Cause], raw: dict[str, np.ndarray], labels: dict[str, list[str]],
              fit: tuple[np.ndarray, tuple[str, ...], np.ndarray], offsets: np.ndarray,
              w: np.ndarray, r: np.ndarray,
              larger: tuple[np.ndarray, tuple[str, ...], np.ndarray] | None) -> None:
    """Physical amplitudes of the detected causes, with their standard deviations: one
    weighted least-squares fit of the residuals on the columns of the model named (the fit's
    own, or the larger set's), the zero point's offset when a cause outside the model is
    detected (displacement mode) and every other detected basis (unprojected, SI)."""
    if not detected:
        return
    others = [c for c in detected if c.name != LARGER]
    model, model_names, x0 = fit if larger is None else larger
    cols = [raw[c.name] for c in others]
    m = np.hstack([model] + ([offsets] if others else []) + cols) * w[:, None]
    coef, *_ = np.linalg.lstsq(m, r * w, rcond=None)
    dof = max(m.shape[0] - int(np.linalg.matrix_rank(m)), 1)
    s2 = float(np.sum((m @ coef - r * w) ** 2)) / dof
    sd = np.sqrt(np.maximum(np.diag(np.linalg.pinv(m.T @ m)) * s2, 0.0))
    if larger is not None:
        lc = next(c for c in detected if c.name == LARGER)
        added = [j for j, nm in enumerate(model_names) if nm not in fit[1]]
        # the values the larger fit would find: where it starts (the fit's values) + the step
        lc.estimates = {model_names[j]: float(x0[j] + coef[j]) for j in added}
        lc.uncertainty = {model_names[j]: float(sd[j]) for j in added}
    k = model.shape[1] + (offsets.shape[1] if others else 0)
    for c, b in zip(others, cols, strict=True):
        vals = dict(zip(labels[c.name], (float(v) for v in coef[k:k + b.shape[1]]), strict=True))
        sds = dict(zip(labels[c.name], (float(v) for v in sd[k:k + b.shape[1]]), strict=True))
        k += b.shape[1]
        if c.name == REVOLUTION:   # amplitude of each joint's sinusoid
            vals = {f'e{j}': float(np.hypot(vals[f'e{j}_sin'], vals[f'e{j}_cos']))
                    for j in (1, 2)}
            sds = {}
        if c.name == OUTLIER:      # each point's reading offset, the norm of its two
            vals = {f'point {p}': float(np.hypot(vals[f'point {p}x'], vals[f'point {p}y']))
                    for p in c.points}
            sds = {}
        c.estimates, c.uncertainty = vals, sds


def for_sweep(sweep, params: kin.FiveBarParams, free, *, mode: str | None = None,
              rotation: float = 0.0, weighted: bool = True) -> Analysis:
    """``analyse`` of a ``sweep.record.Sweep`` fitted to ``params`` (rows in order of
    measurement; a sweep-practice sweep whose readings all arrived along the approach direction
    has one direction per joint; an outlier is named by the sweep's point index)."""
    mode = mode or sweep.mode
    h = mf.predicted_readings(sweep.dq, params, mode, sweep.zero_dq, rotation)
    directions = None
    practice = sweep.practice or {}
    if practice.get('directions') and any(d != 0 for d in practice['directions']):
        directions = np.ones_like(sweep.dq)   # every fitted reading arrived the same way
    return analyse(sweep.meas - h, sweep.dq, params, mode=mode, free=free,
                   zero_dq=sweep.zero_dq, rotation=rotation,
                   sigma=sweep.reading_sigma() if weighted else None, directions=directions,
                   point_labels=sweep.index)


def for_fit(sweep, params: kin.FiveBarParams, free, mode: str | None,
            rotation: float = 0.0) -> Analysis:
    """``for_sweep`` for ``identify``: a sweep the analysis cannot use gives an unavailable
    analysis with the reason, never an exception (the verdict does not depend on it)."""
    try:
        return for_sweep(sweep, params, free, mode=mode, rotation=rotation)
    except (ValueError, np.linalg.LinAlgError) as exc:
        return Analysis(False, message=f'residual-pattern analysis not possible: {exc}')


def mode_mismatch(before: dict[str, float], other: dict[str, float], mode: str,
                  ) -> tuple[str, str] | None:
    """(the mode the readings look like, why) when the nominal model's error statistics
    ``before`` under the declared ``mode`` (``statistics.error_stats``, m) say the readings are
    of the other mode (``other``: the same statistics under it): the mean error above
    ``MODE_MIN_ERROR`` and ``MODE_RATIO`` times the other mode's; None otherwise."""
    declared, alt = before.get('mean'), other.get('mean')
    if declared is None or alt is None or not (np.isfinite(declared) and np.isfinite(alt)):
        return None
    if declared < MODE_MIN_ERROR or declared < MODE_RATIO * alt:
        return None
    looks = meas_eq.ABSOLUTE if mode == meas_eq.DISPLACEMENT else meas_eq.DISPLACEMENT
    what = {meas_eq.ABSOLUTE: 'absolute positions in the base frame',
            meas_eq.DISPLACEMENT: 'displacements from a zero point'}
    return looks, (f'the readings look like {what[looks]}, not {what[mode]}: the nominal '
                   f'model is off by {declared * 1e3:.4g} mm on average in {mode} mode and by '
                   f'{alt * 1e3:.4g} mm in {looks} mode (is the measurement mode right?)')
