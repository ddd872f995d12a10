"""Wheelbase preview (issue 20 item 7): the rear wheels meet the road the front wheels crossed.

Each front corner's Kalman states give the road height under it, ``zr = zu - d``, with ``zu``
the integral of the estimated ``zu'`` (a leaky integral, time constant
:data:`ROAD_LEAK_TIME`: only height differences over a wheelbase matter, and the leak keeps an
estimator bias from growing without bound) and ``d = -Ftire/kt`` the tire deflection. The
heights are stored against the distance travelled, ``s = integral of VEHICLE_SPEED dt``, on a
grid of :data:`GRID_STEP` (linear interpolation in both directions), so the delay to the rear
axle is ``wheelbase / V`` at whatever speed the car drives, varying or not.

A rear corner at ``s - wheelbase`` then knows the road up to ``min(horizon, wheelbase / V)``
seconds ahead: :meth:`RoadPreview.rises` returns its rise over each ``preview_step`` block,
which :class:`~semiactive.control.clipped_optimal.ClippedOptimal` weighs with its LQ preview
taps. Without a valid speed (missing, non-finite, slower than ``min_speed``) there is no
preview, and the stored road is forgotten (the distance is no longer known): preview resumes
once the front has again covered a wheelbase.
"""

from __future__ import annotations

import math

GRID_STEP = 0.02
"""Distance between stored road heights [m] (a 5 ms preview block is 2.5-17.5 cm at 5-35 m/s;
the tire's contact patch, ~0.15 m, smooths the road over several cells anyway)."""
ROAD_LEAK_TIME = 2.0
"""Time constant of the leaky integral of ``zu'`` [s] (10x the longest preview, 0.2 s)."""


class TrackMemory:
    """Road heights [m] of one wheel track against the distance [m], a ring of grid cells."""

    __slots__ = ("_cells", "_n", "_prev_s", "_prev_z", "front", "start")

    def __init__(self, length: float) -> None:
        self._n = max(16, math.ceil(length / GRID_STEP) + 4)
        self._cells = [0.0] * self._n
        self.clear()

    def clear(self) -> None:
        self._prev_s = math.nan
        self._prev_z = 0.0
        self.start = math.inf
        """First distance [m] with a stored height (inf = nothing stored)."""
        self.front = -math.inf
        """Last distance [m] with a stored height."""

    def push(self, s: float, z: float) -> None:
        """The height ``z`` [m] at distance ``s`` [m] (non-decreasing from call to call)."""
        ps = self._prev_s
        cells, n = self._cells, self._n
        if ps != ps:  # first sample since clear
            i = math.ceil(s / GRID_STEP)
            self.start = i * GRID_STEP
            cells[i % n] = z
        elif s > ps:
            pz = self._prev_z
            i0 = math.floor(ps / GRID_STEP) + 1
            i1 = math.floor(s / GRID_STEP)
            slope = (z - pz) / (s - ps)
            for i in range(i0, i1 + 1):
                cells[i % n] = pz + slope * (i * GRID_STEP - ps)
        else:
            return
        self._prev_s, self._prev_z = s, z
        self.front = math.floor(s / GRID_STEP) * GRID_STEP
        # a ring holds its length: older cells are overwritten
        oldest = self.front - (n - 2) * GRID_STEP
        if self.start < oldest:
            self.start = oldest

    def height(self, s: float) -> float:
        """Interpolated height at ``s`` [m] (``start <= s <= front``, not checked)."""
        x = s / GRID_STEP
        i = math.floor(x)
        f = x - i
        cells, n = self._cells, self._n
        a = cells[i % n]
        return a + f * (cells[(i + 1) % n] - a)


class RoadPreview:
    """The road under the front wheels, remembered for the rear wheels (left and right track).

    ``update(speed, front_left, front_right)`` once per control cycle with the speed [m/s] and
    each front corner's ``(zu' [m/s], tire deflection d [m])``; then ``rises(side, ...)``.
    """

    __slots__ = (
        "_leak",
        "_zu",
        "distance",
        "dt",
        "min_speed",
        "speed",
        "tracks",
        "valid",
        "wheelbases",
    )

    def __init__(self, wheelbases: tuple[float, float], dt: float, min_speed: float = 1.0) -> None:
        """``wheelbases`` [m]: front-to-rear axle distance on the left and the right side."""
        if not all(w > 0.0 for w in wheelbases):
            raise ValueError(f"preview needs positive wheelbases (got {wheelbases})")
        self.wheelbases = (float(wheelbases[0]), float(wheelbases[1]))
        self.dt = float(dt)
        self.min_speed = float(min_speed)
        self._leak = math.exp(-self.dt / ROAD_LEAK_TIME)
        # the ring must hold a wheelbase and the longest block past it
        self.tracks = (
            TrackMemory(1.5 * self.wheelbases[0] + 1.0),
            TrackMemory(1.5 * self.wheelbases[1] + 1.0),
        )
        self.reset()

    def reset(self) -> None:
        self.distance = 0.0
        self.speed = math.nan
        self.valid = False
        self._zu = [0.0, 0.0]
        for tr in self.tracks:
            tr.clear()

    def update(
        self,
        speed: float | None,
        front_left: tuple[float, float],
        front_right: tuple[float, float],
    ) -> bool:
        """Advance one cycle; False (and the memory cleared) without a valid speed."""
        if speed is None or not (speed >= self.min_speed) or not math.isfinite(speed):
            if self.valid or self.tracks[0].start != math.inf:
                self.reset()
            return False
        self.valid = True
        self.speed = float(speed)
        self.distance += self.speed * self.dt
        s = self.distance
        leak, dt = self._leak, self.dt
        zu = self._zu
        for k, (vu, d) in enumerate((front_left, front_right)):
            zu[k] = leak * zu[k] + vu * dt
            self.tracks[k].push(s, zu[k] - d)
        return True

    def delay(self, side: int) -> float:
        """Wheelbase / speed [s] of one side (inf without a valid speed)."""
        return self.wheelbases[side] / self.speed if self.valid else math.inf

    def rear_height(self, side: int) -> float | None:
        """Stored road height [m] under the rear wheel of ``side`` now (None if unknown)."""
        if not self.valid:
            return None
        tr = self.tracks[side]
        s0 = self.distance - self.wheelbases[side]
        return tr.height(s0) if tr.start <= s0 <= tr.front else None

    def rises(self, side: int, step: float, blocks: int) -> list[float]:
        """Road rise [m] under the rear wheel of ``side`` (0 left, 1 right) over each of the
        next ``blocks`` blocks of ``step`` seconds, as far as the front has covered it (the
        list is shorter then; empty without a valid speed or before the rear reaches stored
        road)."""
        if not self.valid:
            return []
        tr = self.tracks[side]
        s0 = self.distance - self.wheelbases[side]
        if s0 < tr.start:
            return []
        ds = self.speed * step
        n = min(blocks, int((tr.front - s0) / ds + 1e-9))
        out: list[float] = []
        z = tr.height(s0)
        s = s0
        height = tr.height
        for _ in range(n):
            s += ds
            z1 = height(s)
            out.append(z1 - z)
            z = z1
        return out
