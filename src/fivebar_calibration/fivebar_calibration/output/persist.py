"""Where a calibration's files go and how they are written so that none is ever torn.

Pure Python (no rclpy). Layout under the output folder (default ``$ROS_HOME/fivebar_calibration``,
ROS_HOME defaulting to ``~/.ros``; a namespaced node adds its namespace, e.g.
``~/.ros/fivebar_calibration/robot1``, so two rigs never share a file):

* ``calibration.yaml``: the last good calibration, a parameters file for the driver's
  ``calibration_file`` (``<driver node>: ros__parameters: home_position, link_lengths[,
  link_lengths_extended]``, the record, ``calibration_id`` last);
* ``history/calibration-<UTC time>.yaml``: a copy of every calibration.yaml ever written;
* ``runs/<UTC time>/``: one folder per run: ``sweep.csv`` (rows written as taken), ``bag/``
  (the run as a rosbag2, ``bag_record``), ``report.md``, ``report.json``, the PNG plots and,
  when adopted, copies of calibration.yaml and the exports; failed runs keep their partial CSV,
  bag and report; a run under way has a report too, rewritten at each stage
  (``unfinished_text``), so a killed run's folder says how far it got;
* the exports beside calibration.yaml (``exports``): ``fivebar.ros2_control.xacro``,
  ``cia402_home_offset.yaml``, ``kinematics.yaml``;
* ``latest``: a symlink to the last successful run's folder.

Every file that replaces another goes through ``atomic_write``: a temporary file in the same
folder, fsync, ``os.replace``, fsync of the folder, so a reader (or a driver starting after a
power cut) sees the old or the new complete version, never a mix (tests/test_durability.py
SIGKILLs a writer at random moments to show it). A writer killed before its rename leaves its
temporary file (``.<name>.*.tmp``) behind; ``write_calibration`` removes such leftovers once
they are ``STALE_TEMP_AGE`` old (a younger one may belong to a writer still at work).
"""

from __future__ import annotations

import datetime as _dt
import hashlib
import json
import os
import queue
import subprocess
import tempfile
import threading
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from fivebar_interfaces_py.contract.names import CALIBRATION_FILE_COMPLETE, CALIBRATION_FILE_END

PACKAGE_DIR = 'fivebar_calibration'
CALIBRATION_FILE = 'calibration.yaml'
HISTORY_DIR = 'history'
RUNS_DIR = 'runs'
LATEST_LINK = 'latest'
SWEEP_FILE = 'sweep.csv'
BAG_DIR = 'bag'
REPORT_MD = 'report.md'
REPORT_JSON = 'report.json'
FILE_MODE = 0o644
#: Age (s) after which a temporary file of atomic_write is a dead writer's leftover.
STALE_TEMP_AGE = 3600.0


def ros_home(env: Mapping[str, str] | None = None) -> Path:
    """$ROS_HOME, or ~/.ros when unset (as rcl resolves it)."""
    env = os.environ if env is None else env
    value = env.get('ROS_HOME', '')
    return Path(value).expanduser() if value else Path(env.get('HOME', '~'), '.ros').expanduser()


def default_output_dir(namespace: str = '/', env: Mapping[str, str] | None = None) -> Path:
    """$ROS_HOME/fivebar_calibration[/<namespace>]."""
    base = ros_home(env) / PACKAGE_DIR
    ns = namespace.strip('/')
    return base / ns if ns else base


def output_dir(setting: str, namespace: str = '/', env: Mapping[str, str] | None = None) -> Path:
    """The ``output_dir`` parameter ('' = default), with ~ expanded."""
    return Path(setting).expanduser() if setting else default_output_dir(namespace, env)


def utc_stamp(now: _dt.datetime | None = None) -> str:
    """Compact UTC time for file names, e.g. 20250101T120000.123456Z (sortable, unique enough)."""
    now = now or _dt.datetime.now(_dt.timezone.utc)
    return now.astimezone(_dt.timezone.utc).strftime('%Y%m%dT%H%M%S.%fZ')


def iso_now() -> str:
    return _dt.datetime.now(_dt.timezone.utc).isoformat(timespec='seconds')


def fsync_dir(path: Path) -> None:
    fd = os.open(str(path), os.O_RDONLY | getattr(os, 'O_DIRECTORY', 0))
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def atomic_write(path: Path | str, data: str | bytes) -> Path:
    """Write ``data`` to ``path`` so that it is either the old or the new complete file."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    raw = data.encode() if isinstance(data, str) else data
    fd, tmp = tempfile.mkstemp(prefix=f'.{path.name}.', suffix='.tmp', dir=str(path.parent))
    try:
        os.fchmod(fd, FILE_MODE)  # mkstemp makes 0600; these files are for people and tools
        with os.fdopen(fd, 'wb') as fh:
            fh.write(raw)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise
    fsync_dir(path.parent)
    return path


def remove_stale_temps(folder: Path | str, name: str, age: float = STALE_TEMP_AGE) -> int:
    """Remove atomic_write's temporary files for ``name`` (a glob) in ``folder`` older than
    ``age`` s (left by a writer killed before its rename); returns how many were removed."""
    now = time.time()
    removed = 0
    for tmp in Path(folder).glob(f'.{name}.*.tmp'):
        try:
            if now - tmp.stat().st_mtime >= age:
                tmp.unlink()
                removed += 1
        except FileNotFoundError:   # another writer's rename or cleanup got there first
            pass
    return removed


def atomic_symlink(link: Path, target: str) -> None:
    """Point ``link`` at ``target`` (a relative path) atomically."""
    tmp = link.with_name(f'.{link.name}.{os.getpid()}.tmp')
    try:
        os.unlink(tmp)
    except FileNotFoundError:
        pass
    os.symlink(target, tmp)
    os.replace(tmp, link)
    fsync_dir(link.parent)


def params_file_key(driver_fqn: str) -> str:
    """Node key of a --params-file for the driver: its plain name in the root namespace
    (``fivebar_driver``), its fully qualified name otherwise (``/robot1/fivebar_driver``)."""
    fqn = '/' + driver_fqn.strip('/')
    return fqn[1:] if fqn.count('/') == 1 else fqn


class _Quoted(str):
    """A string the calibration YAML writes single-quoted (a cut inside it breaks the file)."""


class _Dumper(yaml.SafeDumper):
    pass


_Dumper.add_representer(_Quoted, lambda d, v: d.represent_scalar('tag:yaml.org,2002:str',
                                                                  str(v), style="'"))


def calibration_yaml(driver_fqn: str, home_position: Sequence[float],
                     link_lengths: Sequence[float],
                     link_lengths_extended: Sequence[float] | None = (),
                     comment: Mapping[str, Any] | None = None,
                     extra: Mapping[str, Any] | None = None) -> str:
    """The driver's parameters YAML (a parameters file its ``calibration_file`` loads), SI:
    rad and m; ``extra``: more parameters after the geometry (a nested mapping gives dotted
    names: calibration.id).

    ``calibration_id`` comes last, quoted: loaded as a plain ``--params-file`` (which no one
    checks for the end line) a copy cut short anywhere has no id, or a broken quote that the
    YAML parser refuses; the driver takes geometry without an id for 'manual'."""
    # link_lengths_extended always: [] tells a restarted driver to use link_lengths
    params: dict[str, Any] = {
        'home_position': [float(v) for v in home_position],
        'link_lengths': [float(v) for v in link_lengths],
        'link_lengths_extended': [float(v) for v in (link_lengths_extended or [])],
        **(extra or {}),
    }
    if 'calibration_id' in params:
        params['calibration_id'] = _Quoted(params.pop('calibration_id'))
    head = ('# fivebar calibration for the driver (rad, m): start it with '
            '-p calibration_file:=<this file>,\n# which checks it whole before adopting it '
            '(as --params-file nothing checks it)\n')
    head += CALIBRATION_FILE_COMPLETE + '\n'
    for k, v in (comment or {}).items():
        head += f'# {k}: {v}\n'
    body = yaml.dump({params_file_key(driver_fqn): {'ros__parameters': params}},
                     Dumper=_Dumper, default_flow_style=None, sort_keys=False)
    return head + body + CALIBRATION_FILE_END + '\n'


def load_calibration_yaml(path: Path | str, driver_fqn: str) -> dict[str, list[float]]:
    """The parameters a calibration.yaml holds for the driver (tests, tools)."""
    data = yaml.safe_load(Path(path).read_text())
    if not isinstance(data, dict):
        raise ValueError(f'{path}: not a parameters file')
    for key in (params_file_key(driver_fqn), '/' + driver_fqn.strip('/'), '/**'):
        node = data.get(key)
        if isinstance(node, dict) and isinstance(node.get('ros__parameters'), dict):
            return node['ros__parameters']
    raise ValueError(f'{path}: no ros__parameters for {driver_fqn}')


def write_calibration(out_dir: Path, text: str, stamp: str) -> tuple[Path, Path]:
    """calibration.yaml (atomically) and its timestamped copy in history/; returns both paths."""
    out_dir = Path(out_dir)
    copy = atomic_write(out_dir / HISTORY_DIR / f'calibration-{stamp}.yaml', text)
    main = atomic_write(out_dir / CALIBRATION_FILE, text)
    remove_stale_temps(out_dir, CALIBRATION_FILE)
    remove_stale_temps(out_dir / HISTORY_DIR, 'calibration-*.yaml')
    return main, copy


def unfinished_text(what: str, stage: str, done: int, total: int) -> str:
    """The message of the report a run writes while it goes on (at each stage, before its
    outcome replaces it): what a run whose process was killed leaves in its folder."""
    return (f'did not finish: {stage} was under way ({done} of {total} {what} done) when this '
            'report was written; the run rewrites it at each stage and with its outcome at the '
            'end, so if it still says this, the process ended without one (killed?) or the run '
            'is still going')


def run_dir(out_dir: Path, stamp: str) -> Path:
    path = Path(out_dir) / RUNS_DIR / stamp
    path.mkdir(parents=True, exist_ok=True)
    return path


def mark_latest(out_dir: Path, run: Path) -> None:
    atomic_symlink(Path(out_dir) / LATEST_LINK, os.path.relpath(run, out_dir))


def write_json(path: Path, data: Mapping[str, Any]) -> Path:
    return atomic_write(path, json.dumps(to_jsonable(data), indent=2, sort_keys=False) + '\n')


def to_jsonable(value: Any) -> Any:
    """numpy arrays and scalars, tuples and Paths made JSON-friendly (NaN becomes null)."""
    if isinstance(value, Mapping):
        return {str(k): to_jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [to_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return to_jsonable(value.tolist())
    if isinstance(value, np.generic):
        return to_jsonable(value.item())
    if isinstance(value, float) and value != value:
        return None
    if isinstance(value, float) and value in (float('inf'), float('-inf')):
        return None
    if isinstance(value, Path):
        return str(value)
    return value


def config_hash(settings: Mapping[str, Any]) -> str:
    """Short sha256 of the settings that shaped a run (canonical JSON)."""
    blob = json.dumps(to_jsonable(settings), sort_keys=True, separators=(',', ':'))
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


def git_commit(start: Path | str | None = None) -> str:
    """The commit of the source tree this code runs from, or 'unknown' (no git, no repo)."""
    where = Path(start) if start else Path(__file__).resolve().parent
    try:
        out = subprocess.run(['git', '-C', str(where), 'rev-parse', 'HEAD'],
                             capture_output=True, text=True, timeout=5)
    except (OSError, subprocess.SubprocessError):
        return 'unknown'
    commit = out.stdout.strip()
    if out.returncode != 0 or not commit:
        return 'unknown'
    try:
        dirty = subprocess.run(['git', '-C', str(where), 'status', '--porcelain',
                                '--untracked-files=no'],
                               capture_output=True, text=True, timeout=5).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        dirty = ''
    return commit + ('-dirty' if dirty else '')


class BackgroundAppender:
    """Calls ``append(*row)`` (e.g. SweepWriter.append, which fsyncs) in a thread of its own, so
    the sweep moves on while a row is being synced. Rows keep their order; an error is raised
    by the next ``put`` or by ``close``, which waits until every row is written."""

    def __init__(self, append, name: str = 'fivebar-rows') -> None:
        self._append = append
        self._queue: queue.Queue = queue.Queue()
        self._error: BaseException | None = None
        self._thread = threading.Thread(target=self._work, daemon=True, name=name)
        self._thread.start()

    def _work(self) -> None:
        while True:
            row = self._queue.get()
            if row is None:
                return
            if self._error is None:
                try:
                    self._append(*row)
                except BaseException as exc:  # reported to the sweep by put/close
                    self._error = exc

    def _raise(self) -> None:
        if self._error is not None:
            raise self._error

    def put(self, *row) -> None:
        self._raise()
        self._queue.put(row)

    def close(self) -> None:
        if self._thread.is_alive():
            self._queue.put(None)
            self._thread.join()
        self._raise()
