"""Synchronised trapezoidal joint moves under velocity and acceleration limits (pure numpy).

Both joints follow one normalised profile s(t) from 0 to 1, q(t) = start + (goal - start) s(t),
so they start and arrive together along the straight joint-space line (what the path check of
the driver assumes). The normalised limits are the tightest of the joints, so no joint exceeds
its own limits. ``sample`` returns the goal exactly, with velocity exactly 0, from ``duration``
on: the driver relies on that to end a move on the commanded encoder count.
"""

from __future__ import annotations

import numpy as np


def _limits(delta: np.ndarray, vmax: np.ndarray, amax: np.ndarray) -> tuple[float, float]:
    """Normalised velocity/acceleration limits for a move of ``delta`` per joint."""
    d = np.abs(delta)
    moving = d > 0
    if not np.any(moving):
        return np.inf, np.inf
    return float(np.min(vmax[moving] / d[moving])), float(np.min(amax[moving] / d[moving]))


class Trapezoid:
    """Synchronised trapezoidal move from ``start`` to ``goal`` (arrays of the same shape)."""

    def __init__(self, start: np.ndarray, goal: np.ndarray, max_velocity: float | np.ndarray,
                 max_acceleration: float | np.ndarray):
        self.start = np.array(start, dtype=float)
        self.goal = np.array(goal, dtype=float)
        self.delta = self.goal - self.start
        vmax = np.broadcast_to(np.asarray(max_velocity, dtype=float), self.delta.shape)
        amax = np.broadcast_to(np.asarray(max_acceleration, dtype=float), self.delta.shape)
        if not (np.all(vmax > 0) and np.all(amax > 0)):
            raise ValueError('velocity and acceleration limits must be positive')
        if not (np.all(np.isfinite(self.start)) and np.all(np.isfinite(self.goal))):
            raise ValueError('start and goal must be finite')
        vs, acc = _limits(self.delta, vmax, amax)
        if not np.isfinite(vs):
            self.t_acc = self.duration = 0.0
            self.v_peak = self.a = 0.0
            return
        if vs * vs / acc >= 1.0:
            # triangle: the limit velocity is never reached
            self.t_acc = float(np.sqrt(1.0 / acc))
            self.duration = 2.0 * self.t_acc
        else:
            self.t_acc = vs / acc
            self.duration = 1.0 / vs + self.t_acc
        self.a = acc
        self.v_peak = acc * self.t_acc

    @property
    def end(self) -> np.ndarray:
        return self.goal.copy()

    def _s(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        ta, tt, a, vp = self.t_acc, self.duration, self.a, self.v_peak
        s = np.where(
            t < ta, 0.5 * a * t * t,
            np.where(t < tt - ta, 0.5 * a * ta * ta + vp * (t - ta),
                     1.0 - 0.5 * a * (tt - t) ** 2))
        ds = np.where(t < ta, a * t, np.where(t < tt - ta, vp, a * (tt - t)))
        return s, ds

    def sample(self, t: float | np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Position and velocity at time(s) t since the start; shapes (*t.shape, *start.shape)."""
        t = np.asarray(t, dtype=float)
        tc = np.clip(t, 0.0, self.duration)
        s, ds = self._s(tc)
        arrived = t >= self.duration
        s = np.where(arrived, 1.0, s)[..., None]
        ds = np.where(arrived | (t <= 0.0), 0.0, ds)[..., None]
        shape = t.shape + self.start.shape
        pos = (self.start.reshape(-1) + self.delta.reshape(-1) * s).reshape(shape)
        vel = (self.delta.reshape(-1) * ds).reshape(shape)
        # exact arrival: no rounding of start + delta * 1 may survive
        pos[arrived] = self.goal
        return pos, vel

    def stopping(self, t: float) -> Deceleration:
        """The shortest stop along the same path from time t of this move."""
        t = min(max(float(t), 0.0), self.duration)
        s, ds = (float(v) for v in self._s(np.asarray(t)))
        return Deceleration(self.start, self.delta, s, ds, self.a)


class Deceleration:
    """Braking at the move's acceleration limit along its path, from s0 at speed ds0 to rest."""

    def __init__(self, start: np.ndarray, delta: np.ndarray, s0: float, ds0: float, a: float):
        self.start, self.delta = start, delta
        self.s0, self.ds0 = s0, ds0
        self.a = a if a > 0 else 1.0  # no motion: any value, the stop takes no time
        self.duration = ds0 / self.a if ds0 > 0 else 0.0
        self.goal = start + delta * (s0 + 0.5 * ds0 * self.duration)

    @property
    def end(self) -> np.ndarray:
        return self.goal.copy()

    def sample(self, t: float | np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        t = np.asarray(t, dtype=float)
        tc = np.clip(t, 0.0, self.duration)
        stopped = t >= self.duration
        s = self.s0 + self.ds0 * tc - 0.5 * self.a * tc * tc
        ds = np.where(stopped, 0.0, self.ds0 - self.a * tc)
        pos = self.start + self.delta * s[..., None]
        vel = self.delta * ds[..., None]
        pos[stopped] = self.goal
        return pos, vel
