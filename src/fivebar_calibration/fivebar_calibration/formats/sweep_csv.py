"""The sweep CSV of docs/CONTRACT.md: written by the calibration node, read by ``identify``.

Layout: ``# key: value`` meta lines, the header
``index,target_x,target_y,dq1,dq2,meas_x,meas_y,std_x,std_y,n_samples``, one row per measured
point. SI throughout: targets m (base frame), dq rad (joint increments from the home index at
which the point was measured), meas m (averaged interferometer reading), std m (sample standard
deviation of the samples that were averaged; the reading's own standard deviation is
std / sqrt(n_samples)).

Meta keys: ``fivebar_sweep: 1``, ``mode: displacement|absolute``, ``nominal_home_position: a, b``
(rad), ``nominal_link_lengths: e, l1, l2`` (m), ``zero_dq: a, b`` (rad, default 0, 0 = home),
optional ``noise_sigma`` (m per sample, one or two values), ``param_set`` (the parameter set the
sweep was identified with), ``created``, ``rig``; this module also reads an optional
``nominal_link_lengths_extended: e, l11, l12, l21, l22`` (m). Other keys are kept as strings.
Missing nominal values default to the paper's nominal model (meta ``nominal_source:
default``); a missing mode stays None (``identify`` then needs ``--mode``).

* ``SweepWriter(path, meta)``: writes the meta and header at once, then ``append(index,
  target_xy, dq, meas_xy, std_xy, n_samples)`` writes one row, flushes and fsyncs it, so a crash
  loses at most the row being written. ``head_text(meta)`` and ``row_text(...)`` are the same
  text without a file (``bag_read`` builds a sweep from a bag through them and ``parse_sweep``).
* ``read_sweep(path)`` / ``parse_sweep(text)``: a ``Sweep``, or ``SweepFileError`` (a ValueError)
  with a one-line message for any bad file: unreadable, bad meta, missing columns, malformed or
  non-finite values, too few points, duplicated or unreachable points, and columns in the wrong
  unit (mm instead of m, deg instead of rad: named as such). Nothing else escapes.

A sweep made with sweep practice (``sweep_plan.Practice``: unidirectional / bidirectional
approach, several passes, drift reference visits) has four more columns, PRACTICE_COLUMNS
``pass,direction,reference,t``, one row per reading, and meta lines ``approach``,
``pre_travel``, ``approach_direction``, ``passes``, ``drift_correction``, ``drift_reference``.
The reader gives such a file as one row per point (``combine_readings``: the drift seen at the
reference visits removed, the readings arriving along the direction averaged) with the drift,
reversal errors and pass-to-pass spread in ``Sweep.practice``.

A file the writer was interrupted in (a crash, a power cut while it was appending) ends without
a newline: its last row is incomplete, whether it happens to parse or not (a number cut short
still reads as a number). In a fivebar file (``# fivebar_sweep`` meta) such a row is dropped and
``meta['torn_row']`` says so; the rows before it, each complete and synced, are read as usual.
"""

from __future__ import annotations

import datetime as _dt
import math
import os
import re
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from fivebar_calibration.sweep.practice import combine_readings
from fivebar_calibration.sweep.record import COLUMNS, PRACTICE_COLUMNS, Sweep
from fivebar_interfaces_py.model import kinematics as kin
from fivebar_interfaces_py.model import measurement as meas_eq

FORMAT_VERSION = '1'
#: Fewest points a sweep file may hold (a fit needs at least as many points as parameters).
MIN_POINTS = 3
#: Targets closer than this (m) count as the same point.
DUPLICATE_TOL = 1e-9
#: Link lengths above this (m) are taken for a unit mistake (mm written as m).
MAX_LENGTH = 10.0
#: Unit mistakes the reader names: (factor, text). A column is taken for one when it is within
#: a factor UNIT_TOLERANCE of this factor times what the other columns imply (a right file
#: sits near 1: the robot's own errors are a few per cent of its motions).
MM_FOR_M = (1e3, 'mm instead of m')
DEG_FOR_RAD = (180.0 / math.pi, 'deg instead of rad')
UNIT_TOLERANCE = 2.0
_META_LINE = re.compile(r'^#\s*([A-Za-z_][A-Za-z0-9_]*)\s*:\s*(.*?)\s*$')


class SweepFileError(ValueError):
    """A sweep file that cannot be used; the message is one line naming the file and the fault."""


def _floats(text: str) -> list[float]:
    return [float(t) for t in text.replace(',', ' ').split()]


def _fmt(values: Iterable[float]) -> str:
    return ', '.join(repr(float(v)) for v in values)


def _meta_lines(meta: Mapping[str, Any]) -> list[str]:
    mode = meta.get('mode')
    if mode is not None and mode not in meas_eq.MODES:
        raise ValueError(f'mode must be one of {", ".join(meas_eq.MODES)}, got {mode!r}')
    nominal = meta.get('nominal', kin.NOMINAL)
    if not isinstance(nominal, kin.FiveBarParams):
        raise ValueError('meta nominal must be a FiveBarParams')
    reason = nominal.validate()
    if reason:
        raise ValueError(f'meta nominal: {reason}')
    lines = [f'fivebar_sweep: {FORMAT_VERSION}']
    if mode is not None:
        lines.append(f'mode: {mode}')
    lines.append(f'nominal_home_position: {_fmt(nominal.home)}')
    lines.append(f'nominal_link_lengths: {_fmt(nominal.link_lengths)}')
    if not nominal.symmetric:
        lines.append('nominal_link_lengths_extended: '
                     f'{_fmt([nominal.e, nominal.l11, nominal.l12, nominal.l21, nominal.l22])}')
    lines.append(f'zero_dq: {_fmt(np.asarray(meta.get("zero_dq", (0.0, 0.0))).reshape(2))}')
    if meta.get('noise_sigma') is not None:
        lines.append(f'noise_sigma: {_fmt(np.atleast_1d(meta["noise_sigma"]))}')
    created = meta.get('created') or _dt.datetime.now(_dt.timezone.utc).isoformat(
        timespec='seconds')
    lines.append(f'created: {created}')
    skip = {'mode', 'nominal', 'zero_dq', 'noise_sigma', 'created', 'nominal_source',
            'fivebar_sweep'}
    for key, value in meta.items():
        if key in skip:
            continue
        if not re.fullmatch(r'[A-Za-z_][A-Za-z0-9_]*', str(key)):
            raise ValueError(f'meta key {key!r} is not an identifier')
        text = str(value)
        if '\n' in text or '\r' in text:
            raise ValueError(f'meta value of {key} must be one line')
        lines.append(f'{key}: {text}')
    return ['# ' + line for line in lines]


def head_text(meta: Mapping[str, Any], practice: bool = False) -> str:
    """The meta lines and the header line of a sweep file, each ending with a newline
    (``practice``: with PRACTICE_COLUMNS)."""
    columns = COLUMNS + (PRACTICE_COLUMNS if practice else ())
    return '\n'.join(_meta_lines(meta) + [','.join(columns)]) + '\n'


Pair = Sequence[float] | np.ndarray


def row_text(index: int, target_xy: Pair, dq: Pair, meas_xy: Pair, std_xy: Pair,
             n_samples: int, *practice: float) -> str:
    """One row of a sweep file with its newline (SI; floats as repr, so they read back
    exactly); ValueError for wrong sizes or non-finite values. ``practice``: the values of
    PRACTICE_COLUMNS (pass, direction, reference, t) for a file that has them."""
    vals = []
    for name, v in (('target_xy', target_xy), ('dq', dq), ('meas_xy', meas_xy),
                    ('std_xy', std_xy)):
        a = np.asarray(v, dtype=float).ravel()
        if a.size != 2 or not np.all(np.isfinite(a)):
            raise ValueError(f'{name} must be two finite numbers')
        vals.append(a)
    if np.any(vals[3] < 0):
        raise ValueError('std_xy must not be negative')
    if int(n_samples) != n_samples or n_samples < 1:
        raise ValueError('n_samples must be a positive integer')
    row = [str(int(index))] + [repr(float(v)) for a in vals for v in a] + [str(int(n_samples))]
    if practice:
        if len(practice) != len(PRACTICE_COLUMNS) or not math.isfinite(float(practice[3])):
            raise ValueError('a sweep-practice row needs pass, direction, reference and a '
                             'finite t')
        row += [str(int(v)) for v in practice[:3]] + [repr(float(practice[3]))]
    return ','.join(row) + '\n'


class SweepWriter:
    """Write a sweep file row by row; every row is flushed and fsynced as it is appended."""

    def __init__(self, path: str | os.PathLike, meta: Mapping[str, Any],
                 practice: bool = False) -> None:
        self.path = Path(path)
        head = head_text(meta, practice)
        self.practice = practice
        self.n_rows = 0
        self._file = open(self.path, 'w', encoding='utf-8', newline='\n')
        self._write(head)

    def _write(self, text: str) -> None:
        self._file.write(text)
        self._file.flush()
        os.fsync(self._file.fileno())

    def append(self, index: int, target_xy: Sequence[float], dq: Sequence[float],
               meas_xy: Sequence[float], std_xy: Sequence[float], n_samples: int,
               *practice: float) -> None:
        """Write one measured point (SI); ValueError for wrong sizes or non-finite values.
        A file opened with ``practice`` needs pass, direction, reference and t."""
        if self._file.closed:
            raise ValueError('the sweep file is closed')
        if bool(practice) != self.practice:
            raise ValueError('pass, direction, reference and t are needed exactly when the '
                             'file has their columns')
        self._write(row_text(index, target_xy, dq, meas_xy, std_xy, n_samples, *practice))
        self.n_rows += 1

    def close(self) -> None:
        if not self._file.closed:
            self._file.close()

    def __enter__(self) -> SweepWriter:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def write_sweep(path: str | os.PathLike, sweep: Sweep) -> None:
    """Write a whole Sweep (tests, study, tools)."""
    with SweepWriter(path, sweep.meta) as w:
        for i in range(sweep.n_points):
            w.append(sweep.index[i], sweep.targets[i], sweep.dq[i], sweep.meas[i], sweep.std[i],
                     sweep.n_samples[i])


def read_sweep(path: str | os.PathLike, keep_drift: bool = False) -> Sweep:
    """Read and check a sweep file; SweepFileError (one line) for anything wrong with it.

    A file with PRACTICE_COLUMNS gives one row per point (``combine_readings``), the drift
    measured at the reference visits removed unless ``keep_drift``."""
    name = str(path)
    try:
        with open(path, 'rb') as f:
            raw = f.read()
    except OSError as exc:
        raise SweepFileError(f'{name}: cannot read: {exc.strerror or exc}') from None
    try:
        text = raw.decode('utf-8-sig')
    except UnicodeDecodeError:
        raise SweepFileError(f'{name}: not a UTF-8 text file') from None
    return parse_sweep(text, name, keep_drift)


def _parse_meta(key: str, value: str, meta: dict, where: str) -> None:
    def floats(count: Sequence[int]) -> list[float]:
        try:
            vals = _floats(value)
        except ValueError:
            raise SweepFileError(f'{where}: {key} must be numbers, got {value!r}') from None
        if len(vals) not in count or not all(math.isfinite(v) for v in vals):
            want = ' or '.join(str(c) for c in count)
            raise SweepFileError(f'{where}: {key} must be {want} finite numbers, got {value!r}')
        return vals

    if key == 'fivebar_sweep':
        if value != FORMAT_VERSION:
            raise SweepFileError(f'{where}: unsupported sweep format {value!r} '
                                 f'(this reader knows {FORMAT_VERSION})')
        meta[key] = value
    elif key == 'mode':
        if value not in meas_eq.MODES:
            raise SweepFileError(f'{where}: mode must be one of {", ".join(meas_eq.MODES)}, '
                                 f'got {value!r}')
        meta[key] = value
    elif key == 'nominal_home_position':
        vals = floats((2,))
        if max(abs(v) for v in vals) > 2 * math.pi:
            raise SweepFileError(f'{where}: {key} must be in rad (|value| <= 2 pi)')
        meta[key] = vals
    elif key in ('nominal_link_lengths', 'nominal_link_lengths_extended'):
        vals = floats((3,) if key == 'nominal_link_lengths' else (5,))
        if min(vals) <= 0:
            raise SweepFileError(f'{where}: {key} must be positive')
        if max(vals) > MAX_LENGTH:
            raise SweepFileError(f'{where}: {key} must be in m, got {value!r} (mm?)')
        meta[key] = vals
    elif key == 'zero_dq':
        meta[key] = np.array(floats((2,)))
    elif key == 'noise_sigma':
        vals = floats((1, 2))
        if min(vals) < 0:
            raise SweepFileError(f'{where}: noise_sigma must not be negative')
        meta[key] = np.broadcast_to(np.array(vals), (2,)).copy()
    else:
        meta[key] = value


def _nominal(meta: dict, name: str) -> kin.FiveBarParams:
    home = meta.pop('nominal_home_position', None)
    lengths = meta.pop('nominal_link_lengths', None)
    ext = meta.pop('nominal_link_lengths_extended', None)
    meta['nominal_source'] = 'file' if (home or lengths or ext) else 'default'
    p = kin.NOMINAL
    if home is not None:
        p = p.with_home(home)
    if lengths is not None:
        p = p.with_lengths(lengths)
    if ext is not None:
        p = kin.FiveBarParams(p.theta10, p.theta20, *ext)
    reason = p.validate()
    if reason:
        raise SweepFileError(f'{name}: nominal parameters: {reason}')
    return p


def _read_head(lines: list[str], name: str) -> tuple[dict, list[str], int]:
    """(meta, header columns, header line number) of a sweep file's lines."""
    meta: dict = {}
    for lineno, line in enumerate(lines, 1):
        s = line.strip()
        if not s or s == '#':
            continue
        if not s.startswith('#'):
            header = [c.strip() for c in s.split(',')]
            if len(set(header)) != len(header):
                raise SweepFileError(f'{name}:{lineno}: duplicate column names in the header')
            missing = [c for c in COLUMNS if c not in header]
            if missing:
                raise SweepFileError(f'{name}:{lineno}: missing column(s) {", ".join(missing)}')
            return meta, header, lineno
        m = _META_LINE.match(s)
        if not m:
            raise SweepFileError(f'{name}:{lineno}: meta lines must read "# key: value"')
        key, value = m.group(1), m.group(2)
        if key in meta:
            raise SweepFileError(f'{name}:{lineno}: meta key {key} given twice')
        _parse_meta(key, value, meta, f'{name}:{lineno}')
    raise SweepFileError(f'{name}: no header line ({",".join(COLUMNS)})')


def _read_rows(text: str, lines: list[str], header: list[str], header_line: int, meta: dict,
               name: str, columns: Sequence[str] = COLUMNS,
               ) -> tuple[list[list[float]], list[int]]:
    """The data rows (``columns`` order) and their line numbers; a torn last row is
    dropped."""
    pos = [header.index(c) for c in columns]
    rows, linenos = [], []
    # the writer ends every row with a newline: a last line without one is a torn write
    torn = 'fivebar_sweep' in meta and not text.endswith(('\n', '\r')) and \
        len(lines) > header_line
    for lineno in range(header_line + 1, len(lines) + 1):
        s = lines[lineno - 1].strip()
        if not s or s.startswith('#'):
            continue        # a comment among the rows carries no meta
        if torn and lineno == len(lines):
            meta['torn_row'] = (f'line {lineno} dropped: the file ends in the middle of a row '
                                '(the writer was interrupted)')
            continue
        fields = s.split(',')
        if len(fields) != len(header):
            raise SweepFileError(f'{name}:{lineno}: expected {len(header)} fields, got '
                                 f'{len(fields)}')
        try:
            vals = [float(fields[i]) for i in pos]
        except ValueError:
            bad = next(c for c, i in zip(columns, pos, strict=True) if not _is_float(fields[i]))
            raise SweepFileError(f'{name}:{lineno}: {bad} is not a number: '
                                 f'{fields[header.index(bad)].strip()!r}') from None
        for c, v in zip(columns, vals, strict=True):
            if not math.isfinite(v):
                raise SweepFileError(f'{name}:{lineno}: {c} is not finite ({v})')
        rows.append(vals)
        linenos.append(lineno)
    if len(rows) < MIN_POINTS:
        raise SweepFileError(f'{name}: too few points: {len(rows)} (at least {MIN_POINTS})')
    return rows, linenos


def _check_counts(a: np.ndarray, linenos: list[int], name: str) -> None:
    for col, label in ((0, 'index'), (9, 'n_samples')):
        v = a[:, col]
        bad = np.flatnonzero((v != np.round(v)) | (v < (0 if col == 0 else 1)) | (v > 2 ** 53))
        if bad.size:
            want = 'a non-negative integer' if col == 0 else 'a positive integer'
            raise SweepFileError(f'{name}:{linenos[bad[0]]}: {label} must be {want}, '
                                 f'got {v[bad[0]]:g}')
    neg = np.flatnonzero((a[:, 7:9] < 0).any(axis=1))
    if neg.size:
        raise SweepFileError(f'{name}:{linenos[neg[0]]}: std must not be negative')


def parse_sweep(text: str, name: str = '<sweep>', keep_drift: bool = False) -> Sweep:
    """Parse the text of a sweep file (see read_sweep)."""
    if not isinstance(text, str):
        raise SweepFileError(f'{name}: not text')
    lines = text.splitlines()
    meta, header, header_line = _read_head(lines, name)
    extended = all(c in header for c in PRACTICE_COLUMNS)
    rows, linenos = _read_rows(text, lines, header, header_line, meta, name,
                               COLUMNS + PRACTICE_COLUMNS if extended else COLUMNS)
    a = np.array(rows)
    _check_counts(a, linenos, name)
    practice = None
    if extended:
        a, linenos, practice = _combine_rows(a, linenos, name, keep_drift, meta)
    index = a[:, 0].astype(np.int64)
    _check_duplicates(index, a[:, 1:3], linenos, name)
    meta['nominal'] = _nominal(meta, name)
    sweep = Sweep(a[:, 1:3], a[:, 3:5], a[:, 5:7], a[:, 7:9], a[:, 9].astype(np.int64), index,
                  meta, practice)
    _check_units(sweep, name)
    _check_reach(sweep, linenos, name)
    return sweep


def _is_float(s: str) -> bool:
    try:
        float(s)
    except ValueError:
        return False
    return True


def _check_duplicates(index: np.ndarray, targets: np.ndarray, linenos: list[int],
                      name: str) -> None:
    order = np.argsort(index, kind='stable')
    same = np.flatnonzero(np.diff(index[order]) == 0)
    if same.size:
        i, j = order[same[0]], order[same[0] + 1]
        raise SweepFileError(f'{name}:{linenos[j]}: duplicated point: index {index[i]} also on '
                             f'line {linenos[i]}')
    # sort by x then compare neighbours within the tolerance; exact enough for grid sweeps
    with np.errstate(all='ignore'):
        key = np.round(targets / DUPLICATE_TOL)
        order = np.lexsort((key[:, 1], key[:, 0]))
        d = np.all(np.abs(np.diff(targets[order], axis=0)) <= DUPLICATE_TOL, axis=1)
    if np.any(d):
        k = int(np.flatnonzero(d)[0])
        i, j = sorted((int(order[k]), int(order[k + 1])))
        t = targets[i] * 1e3
        raise SweepFileError(f'{name}:{linenos[j]}: duplicated point: target ({t[0]:.6f}, '
                             f'{t[1]:.6f}) mm also on line {linenos[i]}')


def _slope(values: np.ndarray, ref: np.ndarray) -> float | None:
    """k of values ~ k ref (least squares), None without a reference."""
    with np.errstate(all='ignore'):
        den = float(np.sum(ref * ref))
        k = float(np.sum(values * ref)) / den if den > 0 else None
    return k if k is not None and math.isfinite(k) else None


def _check_unit(label: str, values: np.ndarray, ref: np.ndarray, unit: str, limit: float,
                mistake: tuple[float, str], name: str) -> None:
    """Refuse ``values`` that are ``mistake``'s factor times what ``ref`` implies, or that are
    implausibly large (median beyond ``limit``) in ``unit``."""
    if values.size == 0:
        return
    factor, text = mistake
    k = _slope(values, ref)
    if k is not None and 1.0 / UNIT_TOLERANCE < k / factor < UNIT_TOLERANCE:
        raise SweepFileError(f'{name}: {label} are {k:.3g} x what the targets imply: {text}? '
                             '(the file is SI: m, rad)')
    med = float(np.median(np.abs(values)))
    if med > limit:
        hint = f'{text}?' if med / factor <= limit else f'not in {unit}?'
        raise SweepFileError(f'{name}: {label} are implausible: median magnitude {med:.4g} '
                             f'{unit}, beyond {limit:.3g} {unit}: {hint} (the file is SI: m, '
                             'rad)')


def _check_units(sweep: Sweep, name: str) -> None:
    """Columns in the wrong unit (mm instead of m, deg instead of rad), named as such.

    The targets must lie within the nominal robot's reach (median, so one bad row is left to
    the reach check); the joint increments are compared with the nominal inverse kinematics
    of the targets (the controller commanded exactly those), the readings with the targets
    (absolute) or their displacements from the zero point (displacement).
    """
    p = sweep.nominal
    reach = p.e + max(p.l11, p.l12) + max(p.l21, p.l22)
    dist = np.linalg.norm(sweep.targets, axis=1)
    _check_unit('target_x, target_y', dist, np.zeros_like(dist), 'm', reach, MM_FOR_M, name)
    with np.errstate(all='ignore'):
        ik = kin.inverse(sweep.targets, p)
    ok = ik.status != kin.UNREACHABLE
    _check_unit('dq1, dq2', sweep.dq[ok], ik.values[ok] - p.home, 'rad', math.pi, DEG_FOR_RAD,
                name)
    ref = np.zeros_like(sweep.meas)
    if sweep.mode == meas_eq.ABSOLUTE:
        ref = sweep.targets
    elif sweep.mode == meas_eq.DISPLACEMENT:
        ref = sweep.targets - kin.forward(p.home + sweep.zero_dq, p).values
    _check_unit('meas_x, meas_y', sweep.meas, ref, 'm', 2 * reach, MM_FOR_M, name)
    _check_unit('std_x, std_y', sweep.std, np.zeros_like(sweep.std), 'm', 2 * reach, MM_FOR_M,
                name)


def _check_reach(sweep: Sweep, linenos: list[int], name: str) -> None:
    p = sweep.nominal
    with np.errstate(all='ignore'):
        ik = kin.inverse(sweep.targets, p)
        fk = kin.forward(p.home + sweep.dq, p)
    bad = np.flatnonzero((ik.status == kin.UNREACHABLE) | (fk.status == kin.UNREACHABLE))
    if bad.size:
        i = int(bad[0])
        what = 'target' if ik.status[i] == kin.UNREACHABLE else 'joint increments dq'
        t = sweep.targets[i] * 1e3
        raise SweepFileError(f'{name}:{linenos[i]}: unreachable point: the {what} of index '
                             f'{sweep.index[i]} (target ({t[0]:.3f}, {t[1]:.3f}) mm) are out of '
                             f'reach of the nominal model')


# -- sweep practice: several readings per point, reference visits -----------------------------
def _check_practice(a: np.ndarray, linenos: list[int], name: str) -> None:
    for col, label, ok in ((10, 'pass', lambda v: (v == np.round(v)) & (v >= 1)),
                           (11, 'direction', lambda v: np.isin(v, (-1.0, 0.0, 1.0))),
                           (12, 'reference', lambda v: np.isin(v, (0.0, 1.0)))):
        bad = np.flatnonzero(~ok(a[:, col]))
        if bad.size:
            raise SweepFileError(f'{name}:{linenos[bad[0]]}: {label} cannot be '
                                 f'{a[bad[0], col]:g}')


def _combine_rows(a: np.ndarray, linenos: list[int], name: str, keep_drift: bool,
                  meta: dict) -> tuple[np.ndarray, list[int], dict]:
    """``combine_readings`` of a file's rows, with its checks (one line each)."""
    _check_practice(a, linenos, name)
    pts = a[a[:, 12] == 0]
    for k in np.unique(pts[:, 0]):
        sel = np.flatnonzero(a[:, 0] == k)
        sel = sel[a[sel, 12] == 0]
        off = np.abs(a[sel, 1:3] - a[sel[0], 1:3]).max()
        if off > DUPLICATE_TOL:
            raise SweepFileError(f'{name}:{linenos[sel[1]]}: index {int(k)} has another '
                                 f'target than on line {linenos[sel[0]]}')
    anchored = meta.get('mode') == meas_eq.DISPLACEMENT and meta.get('drift_reference') == 'home'
    rows, where, summary = combine_readings(a, keep_drift, anchored)
    if rows.shape[0] < MIN_POINTS:
        raise SweepFileError(f'{name}: too few points: {rows.shape[0]} (at least {MIN_POINTS})')
    return rows, [linenos[i] for i in where], summary
