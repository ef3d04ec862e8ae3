"""The interferometer node's hardware seam: a two-axis position sensor (no rclpy).

``SensorBackend`` is what ``interferometer_node`` reads: a pair of laser interferometers, a laser
tracker, or the simulation (``interferometer_model.SimulatedInterferometer``, fed with the
plant's ground truth). The node owns the wire contract (``measured_position``, ``~/zero``,
``/diagnostics``; keys and values in ``fivebar_interfaces_py.contract.names``, "Position
sensor wire contract"); a backend only answers the calls below, from the node's executor thread.

Time: a position carries the ROS time at which it was true (``stamp`` as the node publishes it,
and ``stamp_ns``, nanoseconds of the same clock): ``~/zero`` waits for a position stamped at or
after the request, so the sensor never zeroes on one older than the request.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

import numpy as np

#: diagnostic_msgs/DiagnosticStatus levels (OK measuring, WARN, ERROR no valid samples)
OK, WARN, ERROR = 0, 1, 2

#: ``read(name)``: the value of one of the node's parameters (arrays as lists).
ParameterReader = Callable[[str], Any]


@dataclass(frozen=True)
class Reading:
    """One sample: position in the measurement frame (m) and the stamp of when it was true."""

    xy: np.ndarray
    stamp: Any


@dataclass(frozen=True)
class SensorStatus:
    """What the node puts on /diagnostics: level, message and the DIAG_* values."""

    level: int
    message: str
    values: dict[str, Any] = field(default_factory=dict)


@runtime_checkable
class SensorBackend(Protocol):
    """A two-axis position sensor behind the interferometer node."""

    #: where its positions come from, for reasons ('ground truth on sim/ground_truth')
    source: str

    def check(self, changes: Mapping[str, Any]) -> str | None:
        """One-line reason to refuse these parameter writes (name -> value), or None."""

    def configure(self, read: ParameterReader) -> None:
        """(Re)read the parameters: at start and after every accepted write."""

    @property
    def latest_stamp_ns(self) -> int | None:
        """Stamp (ns) of the newest position the sensor has, None before the first."""

    def sample(self) -> Reading | None:
        """A reading of the newest position, or None (no fresh position, count lost)."""

    def zero(self) -> None:
        """Zero at the newest position: readings count from here; clears a lost count."""

    def status(self) -> SensorStatus:
        """Level, message and DIAG_* values (mode, zeroed, beam, zero_epoch, noise_sigma)."""
