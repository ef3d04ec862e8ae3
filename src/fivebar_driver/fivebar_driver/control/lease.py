"""The lease on an adopted calibration: a state machine with the time passed in (no rclpy).

A parameter set that changes the geometry and carries ``calibration_lease`` > 0 s starts a lease
(``start``, with the values every leased parameter had before the set). Unless ``confirm`` comes
before the lease runs out, ``due`` hands back those values for the driver to put back (through
its own parameter machinery) and the driver calls ``reverted``. A geometry write without a lease
while one is pending supersedes it (``supersede``): that write is permanent, as every write
without a lease. A second leased write while one is pending restarts the clock but keeps the
values from before the first, so an expiry always returns to the last values nobody leased.

States: ``none`` (no lease, or a permanent write since), ``pending``, ``confirmed``,
``expired`` (reverted). Time is any monotonic clock in seconds.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

from fivebar_interfaces_py.contract import names

NONE, PENDING, CONFIRMED, EXPIRED = 'none', 'pending', 'confirmed', 'expired'


class CalibrationLease:
    """Pending-lease timer and the values to restore on expiry."""

    def __init__(self) -> None:
        self.state = NONE
        self.deadline = math.nan
        self.previous: dict[str, Any] = {}

    @property
    def pending(self) -> bool:
        return self.state == PENDING

    def start(self, previous: Mapping[str, Any], now: float, duration: float) -> None:
        """A leased adoption at ``now`` for ``duration`` s; ``previous``: values before it."""
        if not duration > 0.0 or not math.isfinite(duration):
            raise ValueError('a lease must last a finite time > 0 s')
        if self.state != PENDING:
            self.previous = dict(previous)
        self.state = PENDING
        self.deadline = now + float(duration)

    def left(self, now: float) -> float:
        """Seconds left of a pending lease (0 once due; NaN if none is pending)."""
        return max(0.0, self.deadline - now) if self.pending else math.nan

    def confirm(self, now: float) -> tuple[bool, str]:
        """``~/confirm_calibration``: (success, one line)."""
        if self.state == PENDING and now < self.deadline:
            self.state, self.previous = CONFIRMED, {}
            return True, 'calibration confirmed: it stays adopted'
        if self.state == PENDING:
            return False, ('the calibration lease has run out: the previous values are being '
                           'put back')
        if self.state == EXPIRED:
            return False, 'no calibration lease pending: the last one expired and was reverted'
        return False, 'no calibration lease pending: nothing to confirm'

    def due(self, now: float) -> dict[str, Any] | None:
        """The values to put back when a pending lease has run out at ``now``, else None."""
        if self.state == PENDING and now >= self.deadline:
            return dict(self.previous)
        return None

    def reverted(self) -> None:
        """The driver put the previous values back."""
        self.state, self.previous, self.deadline = EXPIRED, {}, math.nan

    def supersede(self) -> bool:
        """A geometry write without a lease: permanent; True if it ended a pending lease.

        From any state: a confirmed or expired lease no longer describes the values the driver
        runs on either (they are this write's, on no lease)."""
        was = self.state == PENDING
        self.state, self.previous, self.deadline = NONE, {}, math.nan
        return was

    def text(self, now: float) -> str:
        """The ``calibration_lease`` value of ``~/status``."""
        if self.state == PENDING:
            return f'{names.LEASE_PENDING}: {math.ceil(self.left(now)):.0f} s left'
        return {CONFIRMED: names.LEASE_CONFIRMED, EXPIRED: names.LEASE_EXPIRED}.get(
            self.state, names.LEASE_NONE)
