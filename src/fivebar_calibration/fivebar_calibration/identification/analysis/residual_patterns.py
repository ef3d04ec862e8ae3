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
* ``larger_set`` (asymmetric links, a rotated sensor frame): the columns of the ``extended``
  parameter set's Jacobian at the identified parameters (what it frees beyond the fit).

Every basis is taken orthogonal to the fit's own Jacobian first (what the fit absorbed cannot
show in its residuals) and, in displacement mode, to a constant offset of the readings (the
zero point's own error, from whatever cause, offsets every reading alike), all in units of the
reading noise when the sweep gives it. Then a forward selection: the cause whose basis explains
the largest significant part of the residual sum of squares is taken first, the next one given
the first, and so on; a cause is *detected* when its F-test against the rest of the residuals
has p < ``ALPHA`` and it explains at least ``MIN_SHARE`` of the residual variance. ``share`` is
that fraction (the evidence), ``alone`` the fraction the basis explains by itself. On residuals
that are noise each test fires with probability ``ALPHA``.

Pure numpy/scipy; the messages name no interface's flags: ``remedy`` is a key
(``REMEDIES``) each interface phrases with its own parameters.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np
from scipy import special

from fivebar_calibration.identification import model_fit as mf
from fivebar_interfaces_py.model import kinematics as kin
from fivebar_interfaces_py.model import measurement as meas_eq

#: Significance of each cause's F-test, and the least fraction of the residual variance a
#: cause must explain to be named.
ALPHA = 1e-3
MIN_SHARE = 0.05
#: Fewest degrees of freedom the residuals must keep beyond the fit and every basis.
MIN_DOF = 10
#: The parameter set whose extra columns make the ``larger_set`` basis.
LARGEST_SET = 'extended'

DIRECTION, REVOLUTION, TIME, SCALE, LARGER = ('direction', 'once_per_revolution', 'time',
                                              'beam_scale', 'larger_set')
CAUSES = {
    DIRECTION: 'direction-dependent error (backlash, joint or pin clearance)',
    REVOLUTION: 'once-per-revolution error in a joint angle (encoder eccentricity)',
    TIME: 'error growing with time (thermal growth, sensor drift)',
    SCALE: 'error proportional to the distance from the sensor zero along a beam (beam '
           'cosine error, scale)',
    LARGER: 'asymmetric links or a rotated sensor frame (what the extended parameter set frees)',
}
#: remedy key of each cause, and a flag-free sentence for it.
REMEDY_OF = {DIRECTION: 'unidirectional_approach', REVOLUTION: 'encoder', TIME: 'drift_removal',
             SCALE: 'beam_alignment', LARGER: 'param_set'}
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
}

#: Units of the estimates (time counted in points measured, as ``for_sweep`` counts it).
UNITS = {'b1': ' rad', 'b2': ' rad', 'c': ' m', 'e1': ' rad', 'e2': ' rad', 'drift_x': ' m/point',
         'drift_y': ' m/point', 'growth': ' /point', 'rotation': ' rad'}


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

    def to_dict(self) -> dict:
        return asdict(self)

    def evidence(self) -> str:
        """A flag-free phrase: the cause, its share of the residual variance, its estimates."""
        est = ', '.join(f'{k} {v:.2g}{UNITS.get(k, "")}' for k, v in self.estimates.items())
        return (f'{self.cause}: {self.share:.1%} of the residual variance (alone '
                f'{self.alone:.1%}, p = {self.p_value:.2g}' + (f'; {est}' if est else '') + ')')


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


# --------------------------------------------------------------------------- the analysis

def _orth(m: np.ndarray, rtol: float = 1e-8) -> np.ndarray:
    """An orthonormal basis of the columns of m (rank by singular values)."""
    if m.shape[1] == 0:
        return m
    u, s, _ = np.linalg.svd(m, full_matrices=False)
    return u[:, s > rtol * max(float(s[0]), 1e-300)]


def _project_out(b: np.ndarray, qa: np.ndarray) -> np.ndarray:
    return b - qa @ (qa.T @ b)


def _select(r: np.ndarray, dof0: int, bases: dict[str, np.ndarray], alpha: float,
            min_share: float) -> tuple[list[tuple[str, float, float]], np.ndarray]:
    """Forward selection: [(name, share, p)] of the detected causes, and their basis."""
    total = float(r @ r)
    chosen: list[tuple[str, float, float]] = []
    sel = np.zeros((r.size, 0))
    while True:
        ss_sel = float(np.sum((sel.T @ r) ** 2))
        best = None
        for name, b in bases.items():
            if any(name == c[0] for c in chosen):
                continue
            u = _orth(np.hstack([sel, b]))
            df1, df2 = u.shape[1] - sel.shape[1], dof0 - u.shape[1]
            if df1 < 1 or df2 < 1:
                continue
            ss = float(np.sum((u.T @ r) ** 2))
            gain, rest = ss - ss_sel, max(total - ss, 1e-300)
            p = float(special.fdtrc(df1, df2, (gain / df1) / (rest / df2)))   # f.sf
            if best is None or p < best[2] or (p == best[2] and gain > best[1]):
                best = (name, gain, p, u)
        if best is None or best[2] >= alpha or best[1] / total < min_share:
            return chosen, sel
        chosen.append((best[0], best[1] / total, best[2]))
        sel = best[3]


def analyse(resid: np.ndarray, dq: np.ndarray, params: kin.FiveBarParams, *, mode: str,
            free, zero_dq=(0.0, 0.0), rotation: float = 0.0, sigma: np.ndarray | None = None,
            times: np.ndarray | None = None,
            directions: np.ndarray | None = None, alpha: float = ALPHA,
            min_share: float = MIN_SHARE) -> Analysis:
    """The candidate causes of the residuals ``resid`` (N, 2, m, measured minus model) of a fit
    of the parameter set (or names) ``free`` that identified ``params`` (and ``rotation``) from
    readings at joint increments ``dq`` (N, 2) rad, in row order of measurement. ``sigma`` (N,
    2) m: the readings' noise (the fit's weights); ``times`` (N,) s (default: the order);
    ``directions`` (N, 2) +-1 (default: from the order, ``motion_directions`` from
    ``zero_dq``)."""
    r2 = np.asarray(resid, dtype=float).reshape(-1, 2)
    dq = np.asarray(dq, dtype=float).reshape(-1, 2)
    n = r2.shape[0]
    zero_dq = np.asarray(zero_dq, dtype=float)
    prob = mf.make_problem(dq, np.zeros_like(dq), mode=mode, nominal=params, free=free,
                           zero_dq=zero_dq, rotation=rotation)
    a = mf.model_jacobian(prob.x0, prob).reshape(2 * n, -1)
    if mode == meas_eq.DISPLACEMENT:   # the zero point's own error offsets every reading
        a = np.hstack([a, np.tile(np.eye(2), (n, 1))])
    q = dq + params.home
    c = kin.forward(q, params, classify=False).values
    jac = kin.jacobian(q, params, c)
    t = np.arange(n, dtype=float) if times is None else np.asarray(times, dtype=float)
    d = motion_directions(dq, zero_dq) if directions is None else np.asarray(directions, float)
    fields = _basis_fields(q, jac, c, dq, mf.predict(prob.x0, prob), t - t[0], d,
                           meas_eq.rotation_matrix(rotation))
    labels = {k: lab for k, (lab, _) in fields.items()}
    raw = {k: np.column_stack([f.ravel() for f in fl]) for k, (_, fl) in fields.items()}
    big = prob.with_free(mf.free_names(LARGEST_SET))
    raw[LARGER] = mf.model_jacobian(big.x0, big).reshape(2 * n, -1)
    labels[LARGER] = list(big.names)
    w = 1.0 / np.asarray(sigma, dtype=float).ravel() if sigma is not None else np.ones(2 * n)
    r, qa = r2.ravel() * w, _orth(a * w[:, None])
    r = _project_out(r[:, None], qa)[:, 0]
    dof0 = 2 * n - qa.shape[1]
    bases = {k: _orth(_project_out(b * w[:, None], qa)) for k, b in raw.items()}
    total = float(r @ r)
    if dof0 - sum(b.shape[1] for b in bases.values()) < MIN_DOF or total <= 0:
        return Analysis(False, message=f'{n} points leave too few degrees of freedom for the '
                                       'residual-pattern analysis')
    chosen, _ = _select(r, dof0, {k: b for k, b in bases.items() if b.shape[1]}, alpha,
                        min_share)
    causes = []
    for k, b in bases.items():
        alone = float(np.sum((b.T @ r) ** 2)) / total if b.shape[1] else 0.0
        causes.append(Cause(k, CAUSES[k], alone, remedy=REMEDY_OF[k],
                            remedy_text=REMEDIES[REMEDY_OF[k]]))
    by_name = {c.name: c for c in causes}
    for name, share, p in chosen:
        by_name[name].share, by_name[name].p_value, by_name[name].detected = share, p, True
    _estimate([by_name[nm] for nm, _, _ in chosen], raw, labels, a, w, r2.ravel())
    order = [nm for nm, _, _ in chosen] + [k for k in bases if k not in dict.fromkeys(
        nm for nm, _, _ in chosen)]
    explained = sum(s for _, s, _ in chosen)
    return Analysis(True, [by_name[k] for k in order], explained,
                    'no pattern explains the residuals' if not chosen else
                    '; '.join(by_name[nm].evidence() for nm, _, _ in chosen))


def _estimate(detected: list[Cause], raw: dict[str, np.ndarray], labels: dict[str, list[str]],
              a: np.ndarray, w: np.ndarray, r: np.ndarray) -> None:
    """Physical amplitudes of the detected causes: one weighted least-squares fit of the
    residuals on the fit's columns and every detected basis (unprojected, SI)."""
    if not detected:
        return
    cols = [raw[c.name] for c in detected]
    m = np.hstack([a] + cols) * w[:, None]
    coef = np.linalg.lstsq(m, r * w, rcond=None)[0][a.shape[1]:]
    k = 0
    for c, b in zip(detected, cols, strict=True):
        vals = dict(zip(labels[c.name], (float(v) for v in coef[k:k + b.shape[1]]), strict=True))
        k += b.shape[1]
        if c.name == REVOLUTION:   # amplitude of each joint's sinusoid
            vals = {f'e{j}': float(np.hypot(vals[f'e{j}_sin'], vals[f'e{j}_cos']))
                    for j in (1, 2)}
        if c.name == LARGER:
            vals = {nm: v for nm, v in vals.items() if nm in ('rotation',)}
        c.estimates = vals


def for_sweep(sweep, params: kin.FiveBarParams, free, *, mode: str | None = None,
              rotation: float = 0.0, weighted: bool = True) -> Analysis:
    """``analyse`` of a ``sweep.record.Sweep`` fitted to ``params`` (rows in order of
    measurement; a sweep-practice sweep whose readings all arrived along the approach direction
    has one direction per joint)."""
    mode = mode or sweep.mode
    h = mf.predicted_readings(sweep.dq, params, mode, sweep.zero_dq, rotation)
    directions = None
    practice = sweep.practice or {}
    if practice.get('directions') and any(d != 0 for d in practice['directions']):
        directions = np.ones_like(sweep.dq)   # every fitted reading arrived the same way
    return analyse(sweep.meas - h, sweep.dq, params, mode=mode, free=free,
                   zero_dq=sweep.zero_dq, rotation=rotation,
                   sigma=sweep.reading_sigma() if weighted else None, directions=directions)


def for_fit(sweep, params: kin.FiveBarParams, free, mode: str | None,
            rotation: float = 0.0) -> Analysis:
    """``for_sweep`` for ``identify``: a sweep the analysis cannot use gives an unavailable
    analysis with the reason, never an exception (the verdict does not depend on it)."""
    try:
        return for_sweep(sweep, params, free, mode=mode, rotation=rotation)
    except (ValueError, np.linalg.LinAlgError) as exc:
        return Analysis(False, message=f'residual-pattern analysis not possible: {exc}')
