"""Index slip against the calibration record: did homing land on the calibration day's index?

Pure numpy, no rclpy. Homing (``motor.HomingSequence``) drives in the homing direction until
the home switch triggers at angle t, then on to the first index pulse after t
(``homing_index``), and zeroes the counter there. What the drive measures is d = index - t, in
(0, P] with P the index period (2 pi / 64). On the homing a calibration was made on, d = d0
(``calibration_switch_to_index``) and the counter was zeroed on index I0.

Sign, from that physics. Let the switch edge move by delta (|delta| < P/2) in the homing
direction (later). Then t1 = t0 + delta and

* while t1 stays before I0, homing zeroes on I0 again: d1 = d0 - delta, |d1 - d0| < P/2;
* once t1 passes I0, the first index after it is I0 + P: d1 = d0 - delta + P, so d1 - d0 > P/2.
  Homing landed one index LATER (+P in the homing direction): slip n = +1;
* an edge moved earlier (delta < 0) past the index before I0 gives d1 = d0 - delta - P,
  d1 - d0 < -P/2, homing landed one index EARLIER: n = -1.

So n = round((d1 - d0) / P) where |d1 - d0| > P/2 (else 0) is how many periods the zero index
lies after I0 in the homing direction, and ``switch_drift`` = wrap(d1 - d0) into (-P/2, P/2]
equals -delta: the change of the switch-to-index distance, positive when the edge moved earlier.
The joint angles stay true when the believed home moves with the index: home_position +
direction * n * P, ``direction`` +1 where homing runs in the positive joint direction (the
simulated motors, CiA 402 methods 4 and 5) and -1 where it ends below the edge (methods 3, 6).

Where the rule cannot see: a drift larger than P/2 is taken for a smaller one the other way
(delta and delta - P give the same d1). A switch set mid-period (d0 = P/2) is as safe as a switch
can be (it needs a drift over P/2 to slip at all) but if it does drift that far no rule can tell
the slip from a smaller drift the other way; d0 near 0 or P slips after the smallest drift, and
then is told right whenever the drift is below P/2.

A slip, once measured, is a fact about the geometry (the robot is zeroed n P from the index
``home_position`` refers to), not about the record: ``record_write`` says what a record written
alone may do while it stands, so that a recovery ends corrected or uncalibrated, never
calibrated and n P off.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt


@dataclass(frozen=True)
class Slip:
    """The outcome of comparing one homing with the calibration record (per motor)."""

    periods: np.ndarray          # int (2,): n, whole index periods (0 where not checked)
    drift: np.ndarray            # rad (2,): wrap(d1 - d0); NaN where not checked
    checked: np.ndarray          # bool (2,): a record and a measurement existed

    @property
    def any(self) -> bool:
        return bool(np.any(self.periods != 0))

    def shift(self, period: float, direction: float = 1.0) -> np.ndarray:
        """Believed-home shift (rad, (2,)) that keeps the joint angles true: direction*n*P."""
        return float(direction) * self.periods.astype(float) * float(period)


def wrap(x: npt.ArrayLike, period: float) -> np.ndarray:
    """``x`` wrapped into (-period/2, period/2]."""
    x = np.asarray(x, dtype=float)
    return x - period * np.ceil(x / period - 0.5)


def no_slip(n: int = 2) -> Slip:
    return Slip(np.zeros(n, dtype=np.int64), np.full(n, np.nan), np.zeros(n, dtype=bool))


def index_slip(d0: npt.ArrayLike | None, d1: npt.ArrayLike, period: float) -> Slip:
    """Slip of a homing that measured ``d1`` against the record ``d0`` (rad; None/[] = none).

    A motor whose d1 is not finite (a drive that cannot report it) is not checked.
    """
    d1 = np.asarray(d1, dtype=float).reshape(-1)
    if d0 is None or np.size(d0) == 0:
        return no_slip(d1.size)
    diff = d1 - np.asarray(d0, dtype=float).reshape(-1)
    checked = np.isfinite(diff)
    diff = np.where(checked, diff, 0.0)
    n = np.where(np.abs(diff) > 0.5 * period, np.round(diff / period), 0.0).astype(np.int64)
    drift = np.where(checked, wrap(diff, period), np.nan)
    return Slip(n, drift, checked)


def describe(slip: Slip, joint_names: tuple[str, ...], period: float) -> str:
    """One clause for the homing answer, e.g. 'motor_1 homed 1 index later (+5.625 deg) than
    on the calibration day'; '' where nothing slipped."""
    parts = []
    for name, n in zip(joint_names, slip.periods.tolist(), strict=True):
        if n:
            where = 'later' if n > 0 else 'earlier'
            parts.append(f'{name} homed {abs(n)} index {where} '
                         f'({np.degrees(n * period):+.3f} deg) than on the calibration day')
    return ', '.join(parts)


# -- a record written alone while a homing's slip stands ------------------------------------
#: What a write of ``calibration_switch_to_index`` without the geometry does (``record_write``).
KEEP, DROP, REFUSE = 'keep', 'drop', 'refuse'


def record_write(standing: Slip | None, d0: npt.ArrayLike | None, d1: npt.ArrayLike,
                 period: float, joint_names: tuple[str, ...]) -> tuple[str, str]:
    """(KEEP | DROP | REFUSE, one line) for a new record ``d0`` written without geometry.

    ``standing``: the present homing's slip against the record in force (None: no homing
    checked against one). A slip is evidence about the geometry, not about the record: the
    robot is zeroed n index periods away from the index ``home_position`` refers to, whatever
    the record says afterwards. So a record written alone may not make it forget that:

    * no slip stands: KEEP (the record is written as given);
    * the new record gives the present homing the same slip (a re-recorded d0, e.g. the
      status's ``switch_to_home_index``): KEEP, the correction or refusal goes on as before;
    * the record cleared ([]): DROP. Nothing would tie the calibration to an index any more,
      and the present zero is known to be off its index: the calibration no longer describes
      the robot, which runs uncalibrated on the nominal values (the driver writes them in the
      same set). Never calibrated and wrong (kept geometry, no shift: corrected_pose n P off);
    * a record that gives the present homing another slip: REFUSE. It contradicts what the
      drives measured against the record the geometry came with; a record for another index
      comes with the geometry measured on it (a calibration's atomic set).
    """
    if standing is None or not standing.any:
        return KEEP, ''
    what = describe(standing, joint_names, period)
    if d0 is None or np.size(d0) == 0:
        return DROP, (f'index slip: {what}; with the calibration record cleared nothing ties '
                      'the calibration to the index the robot homed on: calibration dropped, '
                      'running uncalibrated on the nominal geometry (recalibrate)')
    new = index_slip(d0, d1, period)
    if np.array_equal(new.periods, standing.periods):
        return KEEP, ''
    return REFUSE, (f'{what} against the record the geometry came with; a record for another '
                    'index comes with the geometry calibrated on it (a calibration), or clear '
                    'it ([]) to run uncalibrated on the nominal geometry, or home again')
