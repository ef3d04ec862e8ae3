"""Sweeps from rosbag2 recordings: a run's own bag, or one a user recorded of their own rig.

Pure Python (no rclpy; ``rosbags`` reads the bag and its CDR messages). ``read_bag(path)``
gives the ``sweep.record.Sweep`` that ``identify`` fits; it is built as the text of a sweep CSV
(``sweep_csv.head_text`` / ``row_text``) and read by ``sweep_csv.parse_sweep``, so a bag passes
the same checks as a CSV and a run's bag gives the same numbers as its ``sweep.csv``.

Points are segmented from the commands and the arrivals: each ``joint_command`` opens a point
(a ``target_pose``, a held-out point, closes it without opening one); the point's joint angles
are its arrival, the first ``joint_states`` after the command (in a user's bag the first at rest
near it, below); its reading is the average (``sampling.average``) of the
``measured_position`` samples taken while it rests.

* A run's bag (it has the ``<node>/sweep_meta`` record, ``recording.sweep_meta``): the meta,
  the driver's home, the planned targets and the sampling settings come from that record; a
  point's samples are exactly those recorded after its arrival, averaged with the node's
  settings (``samples_per_point``, ``outlier_mad_k``, ``max_reading``): the same reading to
  the last bit.
* A bag recorded with ``ros2 bag record`` (no sweep_meta): it needs ``joint_command`` and
  ``joint_states`` (sensor_msgs/JointState, names motor_1/motor_2 or two positions, rad) and
  ``measured_position`` (geometry_msgs/PointStamped, m, stamped when the position was true);
  topics are found by name (``namespace`` picks one rig of several). The mode must be given;
  the nominal model (``nominal``: what the controller ran, dq = joint_states - its home)
  defaults to the paper's. The joint states are at rest within ``ARRIVAL_TOL`` of the command
  and slower than ``REST_VELOCITY``; samples count from ``settle`` s after the arrival (stamps)
  until the next command or until the robot moves; the interferometer is taken to have been
  zeroed at home (zero_dq 0, 0).

* A run's bag made with sweep practice (``approach``, ``passes``, ``drift_correction``): its
  record lists every measurement of the sweep in order (``visits``: plan index or reference
  visit number, pass, arrival direction, reference flag; ``sweep_plan.visit_record``) and the
  drift reference's point; the n-th joint command of the sweep is the n-th measurement, so the
  rows carry the practice columns the node wrote (``t`` from the samples' own stamps) and
  ``parse_sweep`` combines them as it does the run's CSV (drift removed, reversal, spread): the
  same sweep. The joint commands after the sweep (the reference visits around the verification)
  are left out, with a note. A practice run recorded without that list (its ``csv_meta`` has
  ``approach`` but the record no ``visits``) is refused with one line: its sweep.csv is the
  record. Pre-travel moves are not recorded (they are not measurements).

A bag whose writer was killed (no ``metadata.yaml``, or an MCAP file cut short) is read as far
as its complete records go (``salvage_mcap``): the points recorded before the cut, with a note
(``sweep.meta['bag_notes']``); anything unreadable is a ``BagFileError`` (one line).
"""

from __future__ import annotations

import datetime as _dt
import json
import struct
import tempfile
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from rosbags.rosbag2 import Reader
from rosbags.typesys import get_typestore

from fivebar_calibration import settings as cfg
from fivebar_calibration.formats.bag_write import STORE, TYPES
from fivebar_calibration.formats.recording import SWEEP_META_FORMAT
from fivebar_calibration.formats.sweep_csv import SweepFileError, head_text, parse_sweep, row_text
from fivebar_calibration.output import persist
from fivebar_calibration.sweep import sampling
from fivebar_calibration.sweep.practice import stamp_time
from fivebar_calibration.sweep.record import Sweep, make_meta
from fivebar_interfaces_py.contract import names
from fivebar_interfaces_py.contract.naming import resolve
from fivebar_interfaces_py.model import kinematics as kin

#: Joint states within this (rad) of the command count as arrived (a user's bag).
ARRIVAL_TOL = 2e-3
#: Joint velocities below this (rad/s) count as at rest (a user's bag; a run's are exactly 0).
REST_VELOCITY = 0.05
_JOINT = TYPES['joint_command']
_POSE = TYPES['target_pose']
_POINT = TYPES['measured_position']
_STRING = TYPES['sweep_meta']
_MCAP_MAGIC = b'\x89MCAP0\r\n'


class BagFileError(SweepFileError):
    """A bag that cannot be used; the message is one line naming it and the fault."""


def is_bag(path: str | Path) -> bool:
    """A rosbag2 folder (or a run's folder holding one) or an MCAP / sqlite3 bag file."""
    p = Path(path)
    return p.is_dir() or p.suffix in ('.mcap', '.db3')


# -- reading the messages ------------------------------------------------------------------------
def salvage_mcap(data: bytes) -> bytes:
    """An MCAP file cut short, made readable: its complete records (each written whole by the
    writer, the chunks closed at every point), then a data end and a footer without summary,
    which readers then scan record by record."""
    if not data.startswith(_MCAP_MAGIC):
        raise ValueError('not an MCAP file (bad magic)')
    pos = end = len(_MCAP_MAGIC)
    while pos + 9 <= len(data):
        op, size = data[pos], struct.unpack_from('<Q', data, pos + 1)[0]
        if op in (0x0F, 0x02) or pos + 9 + size > len(data):   # data end, footer, torn record
            break
        pos = end = pos + 9 + size
    data_end = bytes([0x0F]) + struct.pack('<QI', 4, 0)
    footer = bytes([0x02]) + struct.pack('<QQQI', 20, 0, 0, 0)
    return data[:end] + data_end + footer + _MCAP_MAGIC


def _bag_path(path: Path) -> Path:
    if path.is_dir() and not (path / 'metadata.yaml').exists() and \
            not any(path.glob('*.mcap')) and (path / persist.BAG_DIR).is_dir():
        return path / persist.BAG_DIR   # a run's folder
    return path


def _messages(path: Path) -> list[tuple[str, str, int, bytes]]:
    """(topic, type, log time ns, raw CDR) of the messages of the types used, in log order."""
    wanted = {_JOINT, _POSE, _POINT, _STRING}
    with Reader(path) as reader:
        conns = [c for c in reader.connections if c.msgtype in wanted]
        return [(c.topic, c.msgtype, t, bytes(raw)) for c, t, raw in reader.messages(conns)]


def load_messages(path: str | Path) -> tuple[list[tuple[str, str, int, bytes]], str | None]:
    """The bag's messages, and why it was incomplete (None when it was not): an incomplete
    MCAP bag is salvaged (``salvage_mcap``)."""
    p = _bag_path(Path(path))
    if not p.exists():
        raise BagFileError(f'{path}: no such bag folder or file')
    try:
        return _messages(p), None
    except Exception as exc:  # rosbags' ReaderError, a missing metadata.yaml, a torn chunk
        first = f'{type(exc).__name__}: {exc}'.splitlines()[0]
        if p.is_dir() and not (p / 'metadata.yaml').exists():
            first = 'no metadata.yaml'
    files = sorted(p.glob('*.mcap')) if p.is_dir() else [p] if p.suffix == '.mcap' else []
    if len(files) != 1:
        raise BagFileError(f'{path}: cannot read the bag ({first})')
    try:
        fixed = salvage_mcap(files[0].read_bytes())
        with tempfile.TemporaryDirectory(prefix='fivebar-bag-') as tmp:
            repaired = Path(tmp) / files[0].name
            repaired.write_bytes(fixed)
            msgs = _messages(repaired)
    except Exception as exc:  # nothing readable left: the one line says why
        raise BagFileError(f'{path}: cannot read the bag ({first}; salvage: '
                           f'{type(exc).__name__}: {exc})'.splitlines()[0]) from None
    return msgs, f'its writer did not close it (killed or cut short): {first}'


# -- segmenting the points -----------------------------------------------------------------------
@dataclass
class _Point:
    index: int
    command: np.ndarray
    q: np.ndarray | None = None
    arrived: int = 0
    left: bool = False
    samples: list = field(default_factory=list)
    stamps: list = field(default_factory=list)   # the samples' own stamps (ns)


def _joints(msg: Any) -> tuple[np.ndarray, np.ndarray] | None:
    """(positions, velocities) of motor_1, motor_2 from a JointState, None if it lacks them."""
    pos, vel, given = list(msg.position), list(msg.velocity), list(msg.name)
    if given:
        where = {n: i for i, n in enumerate(given)}
        if any(n not in where for n in names.JOINT_NAMES) or len(pos) != len(given):
            return None
        pos = [pos[where[n]] for n in names.JOINT_NAMES]
        vel = [vel[where[n]] for n in names.JOINT_NAMES] if len(vel) == len(given) else []
    q = np.array(pos, dtype=float)
    v = np.array(vel, dtype=float) if len(vel) == 2 else np.zeros(2)
    if q.shape != (2,) or not np.all(np.isfinite(q)) or not np.all(np.isfinite(v)):
        return None
    return q, v


def _stamp(msg: Any, log: int) -> int:
    ns = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
    return ns if ns > 0 else log


def _segment(events: Iterable[tuple[int, str, Any]], own: bool, settle: int) -> list[_Point]:
    """The points of a time-ordered stream of (time ns, kind, value) events; see the module
    docstring. ``own``: a run's bag (its one joint_states after a command is the arrival, at
    the run's own tolerance; every sample after it belongs to the point)."""
    points: list[_Point] = []
    cur: _Point | None = None
    for t, kind, value in events:
        if kind in ('joint_command', 'target_pose'):
            cur = None
            if kind == 'joint_command':
                cur = _Point(len(points), value[0])
                points.append(cur)
        elif cur is None:
            continue
        elif kind == 'joint_states':
            q, v = value
            if cur.q is None:
                if own or np.max(np.abs(q - cur.command)) <= ARRIVAL_TOL and \
                        np.max(np.abs(v)) <= REST_VELOCITY:
                    cur.q, cur.arrived = q, t
            elif np.max(np.abs(q - cur.q)) > ARRIVAL_TOL or np.max(np.abs(v)) > REST_VELOCITY:
                cur.left = True
        elif cur.q is not None and not cur.left and (own or t >= cur.arrived + settle):
            cur.samples.append(value[:2])
            cur.stamps.append(value[2])
    return points


def _events(msgs: list[tuple[str, str, int, bytes]], topics: dict[str, str], own: bool,
            notes: list[str]) -> list[tuple[int, str, Any]]:
    """The decoded events of ``topics`` (kind -> topic), ordered by log time (a run's bag) or
    by their stamps (a user's: the sensor's stamps say when a position was true)."""
    store = get_typestore(STORE)
    by_topic = {v: k for k, v in topics.items()}
    out, bad = [], 0
    for topic, msgtype, log, raw in msgs:
        kind = by_topic.get(topic)
        if kind is None:
            continue
        msg: Any = store.deserialize_cdr(raw, msgtype)
        if kind == 'measured_position':
            value: Any = (float(msg.point.x), float(msg.point.y), _stamp(msg, log))
        elif kind == 'target_pose':
            value = None
        else:
            value = _joints(msg)
            if value is None:
                bad += 1
                continue
        out.append((log if own else _stamp(msg, log), kind, value))
    if bad:
        notes.append(f'{bad} joint message(s) without two finite motor_1/motor_2 positions '
                     'skipped')
    out.sort(key=lambda e: e[0])   # stable: equal times keep the bag's order
    return out


# -- the sweep -----------------------------------------------------------------------------------
def _find_topics(msgs: list[tuple[str, str, int, bytes]], namespace: str | None,
                 path: str) -> dict[str, str]:
    """The topics of a user's bag: by name, in ``namespace`` if given, else the only one."""
    present = {(t, m) for t, m, _, _ in msgs}
    out = {}
    for kind, msgtype, required in (('joint_command', _JOINT, True),
                                    ('joint_states', _JOINT, True),
                                    ('measured_position', _POINT, True),
                                    ('target_pose', _POSE, False)):
        name = getattr(names, kind.upper())
        found = sorted(t for t, m in present if m == msgtype and (
            t == resolve(namespace, name) if namespace else t.rsplit('/', 1)[-1] == name))
        if len(found) > 1:
            raise BagFileError(f'{path}: several {name} topics ({", ".join(found)}): give '
                               '--namespace')
        if not found and required:
            raise BagFileError(f'{path}: no {name} topic ({msgtype}) in the bag'
                               + (f' under {namespace}' if namespace else ''))
        if found:
            out[kind] = found[0]
    return out


def _sweep_meta(msgs: list[tuple[str, str, int, bytes]], path: str) -> dict | None:
    store = get_typestore(STORE)
    suffix = '/' + names.CAL_SWEEP_META[2:]
    for topic, msgtype, _, raw in msgs:
        if msgtype == _STRING and topic.endswith(suffix):
            try:
                msg: Any = store.deserialize_cdr(raw, msgtype)
                meta = json.loads(msg.data)
            except ValueError as exc:
                raise BagFileError(f'{path}: {topic} is not JSON: {exc}') from None
            if not isinstance(meta, dict) or meta.get('format') != SWEEP_META_FORMAT:
                raise BagFileError(f'{path}: {topic} is not a {SWEEP_META_FORMAT} record')
            return meta
    return None


def _own_meta(m: dict) -> tuple[dict, np.ndarray]:
    """The CSV meta and the driver's home of a run's sweep meta record."""
    home, lengths = m['nominal_home_position'], m['nominal_link_lengths_extended']
    nominal = kin.FiveBarParams(home[0], home[1], *lengths)
    meta = make_meta(m['mode'], nominal, m.get('zero_dq', (0.0, 0.0)), m.get('noise_sigma'),
                     **m.get('csv_meta', {}))
    return meta, np.asarray(m['home_position'], dtype=float)


def read_bag(path: str | Path, *, mode: str | None = None,
             nominal: kin.FiveBarParams | None = None, namespace: str | None = None,
             settle: float | None = None, keep_drift: bool = False) -> Sweep:
    """The sweep a bag holds (see the module docstring); BagFileError / SweepFileError (one
    line) when it cannot be used. ``mode`` and ``nominal`` apply to a user's bag (a run's own
    come from its record; ``identify`` flags override them later); ``settle`` (s) too (default:
    the node's settle_time). ``keep_drift``: a practice run's readings with the drift left in
    (``sweep_csv.read_sweep``)."""
    name = str(path)
    msgs, cut = load_messages(path)
    notes: list[str] = []
    try:
        sweep = _sweep_of(msgs, name, mode, nominal, namespace, settle, notes, keep_drift)
    except SweepFileError as exc:
        if cut is None:
            raise
        raise BagFileError(f'{exc} (the bag is incomplete: {cut})') from None
    if cut is not None:
        notes.insert(0, f'the bag is incomplete ({cut}): read the {sweep.n_points} points '
                        'recorded before the cut')
    return sweep.with_meta(bag_notes=notes)


def _sweep_of(msgs: list[tuple[str, str, int, bytes]], name: str, mode: str | None,
              nominal: kin.FiveBarParams | None, namespace: str | None, settle: float | None,
              notes: list[str], keep_drift: bool = False) -> Sweep:
    record = _sweep_meta(msgs, name)
    defaults = cfg.Settings()
    if record is not None:
        try:
            meta, home = _own_meta(record)
            topics = {k: record['topics'][k] for k in ('joint_command', 'target_pose',
                                                       'joint_states', 'measured_position')}
            averaging = (int(record['samples_per_point']), float(record['outlier_mad_k']),
                         float(record['max_reading']))
            targets = np.asarray(record.get('targets') or np.zeros((0, 2)), dtype=float)
        except (KeyError, TypeError, ValueError, IndexError) as exc:
            raise BagFileError(f'{name}: the sweep_meta record is malformed '
                               f'({type(exc).__name__}: {exc})') from None
    else:
        p = nominal or kin.NOMINAL
        start = _dt.datetime.fromtimestamp(msgs[0][2] * 1e-9 if msgs else 0, _dt.timezone.utc)
        meta = make_meta(mode, p, created=start.isoformat(timespec='seconds'),
                         rig=f'bag {Path(name).name}')
        home, topics, targets = p.home, _find_topics(msgs, namespace, name), np.zeros((0, 2))
        averaging = (1, defaults.outlier_mad_k, defaults.max_reading)
    practice = None if record is None else _practice_record(record, targets, name)
    wait = defaults.settle_time if settle is None else settle
    points = _segment(_events(msgs, topics, record is not None, notes), record is not None,
                      round(wait * 1e9))
    rows = _rows(points, meta['nominal'], home, targets, averaging, notes, practice)
    sweep = parse_sweep(head_text(meta, practice is not None) + ''.join(rows), name,
                        keep_drift)
    extra: dict[str, Any] = {'source': 'bag', 'bag_own': record is not None}
    if record is None:
        extra['nominal_source'] = 'flag' if nominal is not None else 'default'
    return sweep.with_meta(**extra)


def _practice_record(record: dict, targets: np.ndarray,
                     name: str) -> tuple[np.ndarray, np.ndarray] | None:
    """A sweep-practice run's measurements in order ((K, 4): index, pass, direction,
    reference; ``sweep_plan.visit_record``) and its drift reference point (m); None for a plain
    run. A practice run recorded without them cannot be told apart: BagFileError (one line)."""
    csv_meta = record.get('csv_meta') or {}
    if 'visits' not in record:
        if 'approach' not in csv_meta:
            return None
        raise BagFileError(f'{name}: a sweep-practice run (approach {csv_meta["approach"]}, '
                           f'passes {csv_meta.get("passes", "?")}) recorded without its list of '
                           'measurements: its sweep.csv is the record of the run')
    try:
        visits = np.asarray(record['visits'], dtype=np.int64).reshape(-1, 4)
        reference = np.asarray(record['reference_target'], dtype=float).reshape(2)
        bad = (visits[:, 3] == 0) & ((visits[:, 0] < 0) | (visits[:, 0] >= len(targets)))
        if bad.any():
            raise ValueError(f'measurement of point {visits[bad][0, 0]}, which the plan of '
                             f'{len(targets)} points does not have')
    except (KeyError, TypeError, ValueError) as exc:
        raise BagFileError(f'{name}: the sweep_meta record is malformed '
                           f'({type(exc).__name__}: {exc})') from None
    return visits, reference


def _practice_row(pt: _Point, r: sampling.Reading, practice: tuple[np.ndarray, np.ndarray],
                  targets: np.ndarray, home: np.ndarray, t_first: float | None) -> tuple:
    """(row, time) of a sweep-practice measurement: its columns as the node wrote them."""
    visits, reference = practice
    index, pass_no, direction, ref = (int(v) for v in visits[pt.index])
    t = stamp_time(np.array(pt.stamps, dtype=np.int64))
    t = 0.0 if t is None else t
    start = t if t_first is None else t_first
    return row_text(index, reference if ref else targets[index], pt.q - home, r.mean, r.std,
                    r.n, pass_no, direction, ref, t - start), start


def _rows(points: list[_Point], nominal: kin.FiveBarParams, home: np.ndarray,
          targets: np.ndarray, averaging: tuple[int, float, float], notes: list[str],
          practice: tuple[np.ndarray, np.ndarray] | None = None) -> list:
    """Sweep CSV rows of the points with a reading; what was left out goes to ``notes``.
    ``practice``: a practice run's measurements (``_practice_record``), one row each, with
    the practice columns; the drift reference visits around its verification are not
    sweep measurements (left out, noted)."""
    rows, unread, t_first = [], [], None
    if practice is not None and len(points) > len(practice[0]):
        notes.append(f'{len(points) - len(practice[0])} joint command(s) after the sweep (the '
                     'drift reference visits around the verification) left out')
        points = points[:len(practice[0])]
    for pt in points:
        if pt.q is None or not pt.samples:
            unread.append(pt.index)
            continue
        try:
            r = sampling.average(np.array(pt.samples, dtype=float), *averaging)
        except sampling.SamplingError as exc:
            notes.append(f'point {pt.index} left out: {exc}')
            continue
        if practice is not None:
            row, t_first = _practice_row(pt, r, practice, targets, home, t_first)
            rows.append(row)
            continue
        # a user's bag has no plan: the target is where the nominal model puts the increments
        target = targets[pt.index] if pt.index < len(targets) else \
            kin.forward(nominal.home + pt.q - home, nominal).values
        rows.append(row_text(pt.index, target, pt.q - home, r.mean, r.std, r.n))
    if unread:
        shown = ', '.join(str(i) for i in unread[:8]) + (' ...' if len(unread) > 8 else '')
        notes.append(f'{len(unread)} commanded point(s) without an arrival at rest or samples '
                     f'left out (point {shown})')
    return rows

