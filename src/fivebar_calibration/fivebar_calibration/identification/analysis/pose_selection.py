"""Optimal pose selection: choose k of N candidate points that maximise an observability index.

``select_poses(candidates, k, mode=..., nominal=..., param_set=...)`` designs the sweep at the
nominal model (before any measurement): the identification Jacobian of each candidate point
(2 x p block, model_fit.model_jacobian, columns scaled by their norms over all candidates so
that radians and metres weigh alike) enters the information matrix M = sum_i J_i^T J_i.

* ``criterion='D'``: D-optimality, maximise log det M (the volume of the confidence ellipsoid
  shrinks as det M^-1/2). Greedy forward selection through the matrix determinant lemma
  (det(M + J_i^T J_i) = det M det(I_2 + J_i M^-1 J_i^T), vectorised over all candidates), then
  Fedorov exchange passes (swap a chosen point for the best unchosen one while det M grows).
* ``criterion='O1'``: Borm & Menq's O1 = (sigma_1 ... sigma_p)^(1/p) / sqrt(m) of the scaled
  Jacobian (m = 2k readings). For a fixed k it is a monotone function of det M, so the points
  chosen are the D-optimal ones; the index is reported so that designs of different sizes can
  be compared.

In absolute mode each point carries about the same information on the home, so k points give
about sqrt(N/k) times the error of N: selection helps little there. In displacement mode the
home is seen through the leverage of far points, and a few well-placed points carry most of
the information (measured by bench/bench_identification_accuracy.py).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fivebar_calibration.identification import model_fit as mf
from fivebar_calibration.identification import param_sets as ps
from fivebar_interfaces_py.model import kinematics as kin
from fivebar_interfaces_py.model import measurement as meas_eq

CRITERIA = ('D', 'O1')


@dataclass
class PoseSelection:
    """Chosen candidate rows and the design's observability figures."""

    indices: np.ndarray          # (k,) rows of the candidate array, sorted
    criterion: str
    log_det: float               # log det M of the scaled information matrix
    o1: float                    # Borm & Menq O1 of the scaled Jacobian
    condition_number: float
    exchanges: int               # Fedorov swaps made after the greedy pass


def candidate_jacobian(
    candidates: np.ndarray, *, mode: str, nominal: kin.FiveBarParams = kin.NOMINAL,
    param_set: str = ps.DEFAULT, zero_dq=(0.0, 0.0),
) -> np.ndarray:
    """(N, 2, p) identification Jacobian of candidate target points at the nominal model."""
    c = np.atleast_2d(np.asarray(candidates, dtype=float))
    ik = kin.inverse(c, nominal)
    bad = np.flatnonzero(~ik.ok)
    if bad.size:
        raise ValueError(f'candidate {bad[0]} ({c[bad[0], 0]:.4f}, {c[bad[0], 1]:.4f}) m is '
                         f'{kin.STATUS_TEXT[int(ik.status[bad[0]])]}')
    dq = ik.values - nominal.home
    prob = mf.make_problem(dq, np.zeros_like(dq), mode=mode, nominal=nominal, free=param_set,
                           zero_dq=zero_dq)
    return mf.model_jacobian(prob.x0, prob)


def observability(jac: np.ndarray) -> dict[str, float]:
    """log det M, O1 and condition number of a (m, p) or (N, 2, p) Jacobian (already scaled)."""
    j = jac.reshape(-1, jac.shape[-1])
    s = np.linalg.svd(j, compute_uv=False)
    p = j.shape[1]
    with np.errstate(divide='ignore'):
        log_det = float(2.0 * np.sum(np.log(s)))
        o1 = float(np.exp(np.mean(np.log(s))) / np.sqrt(j.shape[0]))
    return {'log_det': log_det, 'o1': o1,
            'condition_number': float(s[0] / s[-1]) if s[-1] > 0 else float('inf'),
            'p': p}


def _gains(jn: np.ndarray, m_inv: np.ndarray) -> np.ndarray:
    g = np.einsum('nik,kl,njl->nij', jn, m_inv, jn)
    return (1.0 + g[:, 0, 0]) * (1.0 + g[:, 1, 1]) - g[:, 0, 1] * g[:, 1, 0]


def select_from_jacobian(jac: np.ndarray, k: int, criterion: str = 'D',
                         max_passes: int = 50) -> PoseSelection:
    """Choose k of the N blocks of ``jac`` (N, 2, p); see the module docstring."""
    if criterion not in CRITERIA:
        raise ValueError(f'criterion must be one of {", ".join(CRITERIA)}, got {criterion!r}')
    jac = np.asarray(jac, dtype=float)
    if jac.ndim != 3 or jac.shape[1] != 2:
        raise ValueError(f'jacobian must have shape (N, 2, p), got {jac.shape}')
    n, _, p = jac.shape
    if not 1 <= k <= n:
        raise ValueError(f'k must be between 1 and the number of candidates ({n}), got {k}')
    if 2 * k < p:
        raise ValueError(f'{k} points give {2 * k} readings, fewer than the {p} parameters')
    norms = np.linalg.norm(jac.reshape(-1, p), axis=0)
    jn = jac / np.where(norms > 0, norms, 1.0)
    m_full = np.einsum('nik,nil->kl', jn, jn)
    # a tiny ridge makes the first greedy steps well defined (M is singular until p readings)
    m = 1e-9 * np.trace(m_full) / p * np.eye(p)
    chosen = np.zeros(n, dtype=bool)
    order = []
    for _ in range(k):
        gain = _gains(jn, np.linalg.inv(m))
        gain[chosen] = -np.inf
        i = int(np.argmax(gain))
        chosen[i] = True
        order.append(i)
        m = m + jn[i].T @ jn[i]
    m -= 1e-9 * np.trace(m_full) / p * np.eye(p)
    swaps = 0
    for _ in range(max_passes):
        improved = False
        for pos in range(k):
            a = order[pos]
            m_minus = m - jn[a].T @ jn[a]
            sign, _ = np.linalg.slogdet(m_minus)
            if sign <= 0:
                continue
            gain = _gains(jn, np.linalg.inv(m_minus))
            current = gain[a]
            gain[chosen] = -np.inf
            b = int(np.argmax(gain))
            if gain[b] > current * (1.0 + 1e-10):
                chosen[a], chosen[b] = False, True
                order[pos] = b
                m = m_minus + jn[b].T @ jn[b]
                swaps += 1
                improved = True
        if not improved:
            break
    idx = np.sort(np.array(order))
    obs = observability(jn[idx])
    return PoseSelection(idx, criterion, obs['log_det'], obs['o1'], obs['condition_number'],
                         swaps)


def select_poses(
    candidates: np.ndarray, k: int, *, mode: str = meas_eq.DISPLACEMENT,
    nominal: kin.FiveBarParams = kin.NOMINAL,
    param_set: str = ps.DEFAULT, criterion: str = 'D', zero_dq=(0.0, 0.0),
) -> PoseSelection:
    """Choose k of the candidate target points (N, 2), m, for identifying ``param_set``.

    Defaults: displacement mode (the rig's interferometer, zeroed at home) and the registry's
    default parameter set.
    """
    jac = candidate_jacobian(candidates, mode=mode, nominal=nominal, param_set=param_set,
                             zero_dq=zero_dq)
    return select_from_jacobian(jac, k, criterion)
