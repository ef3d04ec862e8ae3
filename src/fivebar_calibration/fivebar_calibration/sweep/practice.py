"""Sweep practice: several readings per point, reference visits, drift and reversal.

Pure numpy. The rows of a sweep made with sweep practice (``record.COLUMNS`` +
``record.PRACTICE_COLUMNS``, one row per reading) become one row per point
(``combine_readings``): the drift seen at the reference visits removed, the readings arriving
along the approach direction averaged, with the drift, reversal errors and pass-to-pass spread
in the summary (``Sweep.practice``).
"""

from __future__ import annotations

import math

import numpy as np

from fivebar_calibration.sweep.record import COLUMNS

DRIFT_METHOD = ('the reference reading minus its value at the zero (displacement mode, the home '
                'point as reference: 0) or at its first visit, interpolated linearly in time '
                'between the visits (held at the end values outside them), subtracted from '
                'every reading; rate: least-squares slope over all visits')


def drift_at(times: np.ndarray, drift: np.ndarray, t: np.ndarray) -> np.ndarray:
    """The drift (N, 2) m at times t (s): the drift (K, 2) m seen at the reference visits at
    ``times`` (K,) s, ascending, interpolated linearly between them and held at the end values
    outside them (DRIFT_METHOD)."""
    d = np.asarray(drift, dtype=float).reshape(-1, 2)
    return np.column_stack([np.interp(t, times, d[:, j]) for j in range(2)])


def stamp_time(stamps: np.ndarray) -> float | None:
    """When a reading was taken (s): the mean of its samples' own stamps (int64 ns, the
    sensor's clock, the one its drift runs on; the sweep file's ``t``), None without stamps."""
    st = np.asarray(stamps, dtype=np.int64)
    if not st.size:
        return None
    return float(st[0]) * 1e-9 + float(np.mean(st - st[0])) * 1e-9


def _drift(ref: np.ndarray, t: np.ndarray, anchored: bool) -> tuple[np.ndarray, dict | None]:
    """The drift (N, 2) m at times t from the reference rows (PRACTICE layout), and its
    summary; zero drift and None with fewer than two visits. ``anchored``: the reference is
    where the sensor was zeroed, so its reading is the drift since the zero itself."""
    if ref.shape[0] < 2:
        return np.zeros((t.size, 2)), None
    ref = ref[np.argsort(ref[:, 13], kind='stable')]
    tr, rel = ref[:, 13], ref[:, 5:7] - (0.0 if anchored else ref[0, 5:7])
    drift = drift_at(tr, rel, t)
    span = float(tr[-1] - tr[0])
    rate = [float(np.polyfit(tr, rel[:, j], 1)[0]) for j in range(2)] if span > 0 else \
        [math.nan, math.nan]
    return drift, {'visits': int(ref.shape[0]), 'reference_target': ref[0, 1:3].tolist(),
                   'times': tr.tolist(), 'readings': rel.tolist(), 'rate': rate,
                   'total': rel[-1].tolist(), 'max': float(np.max(np.linalg.norm(rel, axis=1))),
                   'span': span, 'since': 'the zero' if anchored else 'the first visit',
                   'method': DRIFT_METHOD}


def _reversal(pts: np.ndarray, meas: np.ndarray) -> dict | None:
    """Per point, the mean over passes of |reading arriving along +1 - along -1| (m)."""
    per: dict[int, list[float]] = {}
    for k in np.unique(pts[:, 0]).astype(int):
        for p in np.unique(pts[pts[:, 0] == k, 10]):
            sel = (pts[:, 0] == k) & (pts[:, 10] == p)
            plus, minus = sel & (pts[:, 11] == 1), sel & (pts[:, 11] == -1)
            if plus.any() and minus.any():
                d = meas[plus].mean(axis=0) - meas[minus].mean(axis=0)
                per.setdefault(int(k), []).append(float(np.linalg.norm(d)))
    if not per:
        return None
    errors = [float(np.mean(v)) for v in per.values()]
    return {'points': list(per), 'errors': errors, 'mean': float(np.mean(errors)),
            'max': float(np.max(errors))}


def _spread(pts: np.ndarray, meas: np.ndarray) -> dict | None:
    """Pass-to-pass spread (m) of a point's readings (same direction): RMS and largest of the
    per-point standard deviations; None with a single pass."""
    sds = []
    for k in np.unique(pts[:, 0]):
        for d in np.unique(pts[pts[:, 0] == k, 11]):
            sel = (pts[:, 0] == k) & (pts[:, 11] == d)
            if np.count_nonzero(sel) > 1:
                sds.append(float(np.linalg.norm(np.std(meas[sel], axis=0, ddof=1))))
    if not sds:
        return None
    return {'rms': float(np.sqrt(np.mean(np.square(sds)))), 'max': float(np.max(sds))}


def combine_readings(a: np.ndarray, keep_drift: bool = False, anchored: bool = False,
                     ) -> tuple[np.ndarray, list[int], dict]:
    """One row per point (COLUMNS layout) from the rows of a sweep-practice file
    (COLUMNS + PRACTICE_COLUMNS): the drift seen at the reference visits removed (unless
    ``keep_drift``), then every reading of a point arriving along the approach direction or
    direct (those against it give the reversal error) averaged (meas, dq), their sample
    standard deviations pooled (RMS) and their sample counts summed. ``anchored``: the
    reference point is the zero point (displacement mode, ``drift_reference: home``), its
    readings the drift since the zero. Returns the rows, the
    position in ``a`` of each point's first reading, and the practice summary."""
    is_ref = a[:, 12] == 1
    pts, ref = a[~is_ref], a[is_ref]
    drift, info = _drift(ref, pts[:, 13], anchored)
    meas = pts[:, 5:7] - (0.0 if keep_drift else drift)
    if info is not None:
        info['removed'] = not keep_drift
        info['at_readings_max'] = float(np.max(np.linalg.norm(drift, axis=1))) \
            if drift.size else 0.0
    order = np.flatnonzero(~is_ref)
    uniq, first = np.unique(pts[:, 0], return_index=True)
    # arrivals against the direction give the reversal only: the zero (displacement mode) and
    # every reference visit were taken arriving along it
    fit = pts[:, 11] >= 0 if np.any(pts[:, 11] >= 0) else np.ones(pts.shape[0], bool)
    rows, where = [], []
    for i in np.sort(first):
        sel = (pts[:, 0] == pts[i, 0]) & fit
        sel = sel if sel.any() else pts[:, 0] == pts[i, 0]
        rows.append(np.concatenate([pts[i, 0:3], pts[sel, 3:5].mean(axis=0),
                                    meas[sel].mean(axis=0),
                                    np.sqrt(np.mean(pts[sel, 7:9] ** 2, axis=0)),
                                    [pts[sel, 9].sum()]]))
        where.append(int(order[i]))
    summary = {'readings': int(pts.shape[0]), 'points': int(uniq.size),
               'passes': int(pts[:, 10].max()) if pts.size else 0,
               'directions': sorted(int(d) for d in np.unique(pts[:, 11])),
               'reference_visits': int(ref.shape[0]), 'drift': info,
               'reversal': _reversal(pts, meas), 'repeatability': _spread(pts, meas)}
    return np.array(rows).reshape(-1, len(COLUMNS)), where, summary
