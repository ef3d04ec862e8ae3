"""A run recorded as a rosbag2 (MCAP storage) in its folder, with the ``rosbags`` library.

Pure Python (no rclpy: ``rosbags`` writes rosbag2 and serialises CDR itself, with the Jazzy
type store). ``BagRecorder`` is the ``recording.Recorder`` the calibration node gives each run
(``record_bag``, default true): ``runs/<time>/bag/`` holds ``metadata.yaml`` and ``bag.mcap``,
which ``ros2 bag info``, ``ros2 bag play`` and ``rosbags`` open. Standard message types only:

* ``joint_command`` (sensor_msgs/JointState): each joint command as sent (rad);
* ``target_pose`` (geometry_msgs/PoseStamped): each pose command (held-out points, m);
* ``joint_states`` (sensor_msgs/JointState): the angles at each arrival (velocity 0);
* ``measured_position`` (geometry_msgs/PointStamped): every raw sample a reading used, stamped
  with its own stamp;
* ``/diagnostics`` (diagnostic_msgs/DiagnosticArray): the sensor's status at zeroing and at
  the end;
* ``<node>/progress`` (diagnostic_msgs/DiagnosticStatus): the run's progress;
* ``<node>/result`` (std_msgs/String): the run's record (JSON, as ``~/result``);
* ``<node>/sweep_meta`` (std_msgs/String): what ``identify`` needs (``recording.sweep_meta``).

Messages are written as they are taken, with strictly increasing log times (the recorder's
clock, ``clock`` ns; the messages' own stamps are in their headers). The MCAP writer keeps its
messages in an in-memory chunk: after each point (``samples``) and each meta, diagnostics or
result record the chunk is closed and the file flushed to the OS, so a writer killed mid-run
leaves every point it recorded before on disk (``bag_read`` recovers them). The library writes
the MCAP summary and ``metadata.yaml`` only at ``close``; ``close`` then fsyncs both.
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any, Literal

import numpy as np
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

from fivebar_calibration import persist
from fivebar_calibration.recording import BagTopics
from fivebar_calibration.rig_port import DiagStatus
from fivebar_calibration.sampling import Reading
from fivebar_interfaces_py import names

#: rosbag2 metadata version written (8: read by Jazzy's rosbag2 and every later one).
BAG_VERSION: Literal[8] = 8
#: The type store of the messages.
STORE = Stores.ROS2_JAZZY
TYPES = {'joint_command': 'sensor_msgs/msg/JointState',
         'target_pose': 'geometry_msgs/msg/PoseStamped',
         'joint_states': 'sensor_msgs/msg/JointState',
         'measured_position': 'geometry_msgs/msg/PointStamped',
         'diagnostics': 'diagnostic_msgs/msg/DiagnosticArray',
         'progress': 'diagnostic_msgs/msg/DiagnosticStatus',
         'result': 'std_msgs/msg/String', 'sweep_meta': 'std_msgs/msg/String'}


def _split(ns: int) -> tuple[int, int]:
    return ns // 1_000_000_000, ns % 1_000_000_000


class BagRecorder:
    """``recording.Recorder`` into ``<folder>/bag`` (see the module docstring)."""

    def __init__(self, topics: BagTopics | None = None,
                 clock: Callable[[], int] = time.time_ns) -> None:
        self.topics = topics or BagTopics()
        self._clock = clock
        self._writer: Writer | None = None
        self._store: Any = None        # the type store, loaded at open (a few tenths of a s)
        self._conns: dict[str, Any] = {}
        self._last = 0
        self.path: Path | None = None
        self.count = 0

    # -- messages ------------------------------------------------------------------------------
    def _t(self, name: str) -> Any:
        return self._store.types[name]

    def _header(self, stamp: int, frame: str = '') -> Any:
        sec, nsec = _split(stamp)
        return self._t('std_msgs/msg/Header')(self._t('builtin_interfaces/msg/Time')(sec, nsec),
                                              frame)

    def _joint_state(self, stamp: int, q: np.ndarray) -> Any:
        return self._t(TYPES['joint_states'])(
            self._header(stamp), list(names.JOINT_NAMES), np.asarray(q, dtype=np.float64),
            np.zeros(2), np.zeros(0))

    def _status(self, s: DiagStatus) -> Any:
        kv = self._t('diagnostic_msgs/msg/KeyValue')
        return self._t(TYPES['progress'])(int(s.level), s.name, s.message, s.hardware_id,
                                          [kv(str(k), str(v)) for k, v in s.values.items()])

    def _tick(self) -> int:
        """The next log time (ns): the clock, strictly after the last one written, so that
        readers merging the chunks by time keep the order of the run."""
        self._last = max(int(self._clock()), self._last + 1)
        return self._last

    def _write(self, key: str, msg: Any, at: int | None = None, flush: bool = False) -> None:
        if self._writer is None:
            return
        self._writer.write(self._conns[key], self._tick() if at is None else at,
                           self._store.serialize_cdr(msg, TYPES[key]))
        self.count += 1
        if flush:
            self._flush()

    def _flush(self) -> None:
        """Close the writer's chunk and hand the file to the OS: a killed writer keeps it."""
        storage = self._writer.storage if self._writer is not None else None
        close_chunk = getattr(storage, 'close_chunk', None)
        bio = getattr(storage, 'bio', None)
        if close_chunk is None or bio is None:
            return   # another storage plugin: what it wrote is up to it
        close_chunk()
        bio.flush()

    # -- Recorder ------------------------------------------------------------------------------
    def open(self, folder: Path) -> Path:
        self._store = get_typestore(STORE)
        self.path = Path(folder) / persist.BAG_DIR
        self._writer = Writer(self.path, version=BAG_VERSION, storage_plugin=StoragePlugin.MCAP)
        self._writer.open()
        self._conns = {key: self._writer.add_connection(getattr(self.topics, key), msgtype,
                                                        typestore=self._store)
                       for key, msgtype in TYPES.items()}
        self._flush()   # the schemas and channels first: a bag cut anywhere names its topics
        return self.path

    def sweep_meta(self, meta: Mapping[str, Any]) -> None:
        record = {**meta, 'topics': self.topics.as_dict()}
        self._write('sweep_meta', self._t(TYPES['sweep_meta'])(json.dumps(record)), flush=True)

    def command(self, joints: np.ndarray | None, pose: np.ndarray | None) -> None:
        stamp = self._tick()
        if joints is not None:
            self._write('joint_command', self._joint_state(stamp, joints), stamp)
        elif pose is not None:
            t = self._t
            pose_msg = t('geometry_msgs/msg/Pose')(
                t('geometry_msgs/msg/Point')(float(pose[0]), float(pose[1]), 0.0),
                t('geometry_msgs/msg/Quaternion')(0.0, 0.0, 0.0, 1.0))
            self._write('target_pose', t(TYPES['target_pose'])(
                self._header(stamp, names.BASE_FRAME), pose_msg), stamp)

    def arrival(self, q: np.ndarray) -> None:
        stamp = self._tick()
        self._write('joint_states', self._joint_state(stamp, q), stamp)

    def samples(self, reading: Reading) -> None:
        point, stamped = self._t('geometry_msgs/msg/Point'), self._t(TYPES['measured_position'])
        for (x, y), stamp in zip(reading.samples.tolist(), reading.stamps.tolist(),
                                 strict=True):
            self._write('measured_position', stamped(
                self._header(int(stamp), names.INTERFEROMETER_FRAME), point(x, y, 0.0)))
        self._flush()

    def diagnostics(self, status: DiagStatus | None) -> None:
        if status is not None:
            stamp = self._tick()
            self._write('diagnostics', self._t(TYPES['diagnostics'])(
                self._header(stamp), [self._status(status)]), stamp, flush=True)

    def progress(self, status: DiagStatus) -> None:
        self._write('progress', self._status(status))

    def result(self, result: Mapping[str, Any]) -> None:
        text = json.dumps(persist.to_jsonable(result), allow_nan=False)
        self._write('result', self._t(TYPES['result'])(text), flush=True)

    def close(self) -> None:
        writer, self._writer = self._writer, None
        if writer is None:
            return
        writer.close()
        assert self.path is not None
        for f in self.path.iterdir():
            with open(f, 'rb') as fh:
                os.fsync(fh.fileno())
        persist.fsync_dir(self.path)

