"""MR damper map ``Fd(v, i)`` and its inverse ``i(v, Fd)`` (thesis section 5.3, Fig 5.5-5.7).

The map is a table of damper force [N] on a velocity grid [m/s] x current grid [A], thesis sign
(``Fd <= 0`` for rattle velocity ``v > 0``, see docs/architecture.md). Between grid points it is
bilinear; outside the velocity grid the edge value holds (no extrapolation), currents are clamped
to ``[0, i_max]``.

Inverse rules (Fig 5.7, :meth:`DamperMap.current_for`):

* a demand with the sign of the velocity (it would need an active device) -> 0 A;
* a demand weaker than the zero-current force at that velocity -> 0 A;
* a demand stronger than the force at ``i_max`` -> ``i_max``;
* in between: the current whose (bilinear) force equals the demand, so
  ``force(v, current_for(v, F)) == F``; monotone non-decreasing in ``|F|``.
* at ``v == 0`` every current gives 0 N: a semi-active damper cannot produce force there, no
  current realises a non-zero demand better than another, so the map asks for nothing -> 0 A
  (the softest setting, as for an active demand). Asking ``i_max`` here commanded full current
  on every corner for the first cycle after an estimator reset (its rattle velocity is exactly 0
  then); a NaN input gives 0 A too. The result is always a finite current in ``[0, i_max]``.

The grids must resolve something physical (:data:`MIN_VELOCITY_STEP`, :data:`MIN_CURRENT_STEP`)
and stay within physical bounds (:data:`MAX_ABS_VELOCITY`, :data:`MAX_CURRENT`,
:data:`MAX_ABS_FORCE`): a grid of +-1e-320 m/s loads as numbers but its cell widths overflow
``1 / dv`` to infinity, and the inverse would return NaN.

The grids and the table are checked when a map is built (the invariants the inverse relies
on); every problem is a :class:`DamperMapError` naming the source and the field. The file format
(YAML read and write, built-in maps) is :mod:`semiactive.damper_file`: this module does no I/O.
"""

from __future__ import annotations

from bisect import bisect_right
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import numpy.typing as npt

from semiactive.errors import UserError

FloatArray = npt.NDArray[np.float64]

MIN_VELOCITY_STEP = 1e-6
"""Smallest velocity grid step [m/s] a map may have (1 um/s: far below any travel sensor's
resolution differentiated at 1 kHz, far above the float range where ``1 / dv`` overflows)."""
MIN_CURRENT_STEP = 1e-6
"""Smallest current grid step [A] (1 uA, below any amplifier's resolution)."""
MAX_ABS_VELOCITY = 100.0
"""Largest |rattle velocity| [m/s] on a grid (a suspension moves < 10 m/s)."""
MAX_CURRENT = 100.0
"""Largest current [A] on a grid (MR damper coils take a few A)."""
MAX_ABS_FORCE = 1e6
"""Largest |force| [N] in a table (a car damper: a few kN)."""


class DamperMapError(UserError):
    """A damper map (file or arrays) is malformed; ``str()`` names the file and the field."""


class DamperMap:
    """Forward and inverse MR damper characteristic on a rectangular grid (section 5.3).

    Attributes ``velocity_grid`` (m/s, strictly increasing, negative to positive, contains 0),
    ``current_grid`` (A, strictly increasing from 0 to ``i_max``), ``force_table`` (N, shape
    ``(n_current, n_velocity)``) are read-only numpy arrays; the hot-path methods work on
    private python lists.
    """

    __slots__ = (
        "_abs_cols",
        "_cols",
        "_cur",
        "_inv_dv",
        "_nv",
        "_vel",
        "current_grid",
        "fit_quality",
        "force_table",
        "i_max",
        "provenance",
        "source",
        "velocity_grid",
        "warnings",
    )

    def __init__(
        self,
        velocity_grid: npt.ArrayLike,
        current_grid: npt.ArrayLike,
        force_table: npt.ArrayLike,
        *,
        source: str = "<memory>",
        provenance: Mapping[str, Any] | None = None,
        fit_quality: Mapping[str, Any] | None = None,
        warnings: Sequence[str] = (),
    ) -> None:
        v = _float_array(velocity_grid, source, "velocity_grid", ndim=1)
        i = _float_array(current_grid, source, "current_grid", ndim=1)
        f = _float_array(force_table, source, "force", ndim=2)
        _validate(v, i, f, source)
        for a in (v, i, f):
            a.flags.writeable = False
        self.velocity_grid = v
        self.current_grid = i
        self.force_table = f
        self.i_max = float(i[-1])
        self.source = source
        self.provenance = dict(provenance or {})
        self.fit_quality = dict(fit_quality or {})
        self.warnings = list(warnings)
        self._vel: list[float] = v.tolist()
        self._cur: list[float] = i.tolist()
        self._nv = len(self._vel)
        self._inv_dv = [1.0 / (b - a) for a, b in zip(self._vel, self._vel[1:], strict=False)]
        # per velocity column: forces and |forces| over the current grid (python floats)
        self._cols: list[list[float]] = f.T.tolist()
        self._abs_cols: list[list[float]] = np.abs(f.T).tolist()

    def __repr__(self) -> str:
        return (
            f"DamperMap(source={self.source!r}, {len(self._vel)} velocities "
            f"{self._vel[0]:g}..{self._vel[-1]:g} m/s, "
            f"{len(self._cur)} currents 0..{self.i_max:g} A)"
        )

    def _cell(self, v: float) -> tuple[int, float]:
        """Velocity cell index j and weight w in [0, 1] (edge-clamped)."""
        vel = self._vel
        if v <= vel[0]:
            return 0, 0.0
        if v >= vel[-1]:
            return self._nv - 2, 1.0
        j = bisect_right(vel, v) - 1
        return j, (v - vel[j]) * self._inv_dv[j]

    def force(self, rattle_velocity: float, current: float) -> float:
        """Damper force [N] at ``rattle_velocity`` [m/s] and ``current`` [A] (bilinear)."""
        j, w = self._cell(rattle_velocity)
        a = self._cols[j]
        b = self._cols[j + 1]
        cur = self._cur
        if current <= 0.0:
            k, u = 0, 0.0
        elif current >= self.i_max:
            k, u = len(cur) - 2, 1.0
        else:
            k = bisect_right(cur, current) - 1
            u = (current - cur[k]) / (cur[k + 1] - cur[k])
        lo = a[k] + w * (b[k] - a[k])
        hi = a[k + 1] + w * (b[k + 1] - a[k + 1])
        return lo + u * (hi - lo)

    def forces(self, rattle_velocity: npt.ArrayLike, current: npt.ArrayLike) -> FloatArray:
        """Vectorised :meth:`force` over broadcast numpy arrays (same rules)."""
        v, c = np.broadcast_arrays(
            np.asarray(rattle_velocity, dtype=float), np.asarray(current, dtype=float)
        )
        vg, cg, tab = self.velocity_grid, self.current_grid, self.force_table
        vc = np.clip(v, vg[0], vg[-1])
        cc = np.clip(c, 0.0, self.i_max)
        j = np.clip(np.searchsorted(vg, vc, side="right") - 1, 0, len(vg) - 2)
        k = np.clip(np.searchsorted(cg, cc, side="right") - 1, 0, len(cg) - 2)
        w = (vc - vg[j]) / (vg[j + 1] - vg[j])
        u = (cc - cg[k]) / (cg[k + 1] - cg[k])
        lo = tab[k, j] + w * (tab[k, j + 1] - tab[k, j])
        hi = tab[k + 1, j] + w * (tab[k + 1, j + 1] - tab[k + 1, j])
        return np.asarray(lo + u * (hi - lo), dtype=float)

    def current_for(self, rattle_velocity: float, force_demand: float) -> float:
        """Coil current [A] in ``[0, i_max]`` realising ``force_demand`` [N] (rules above)."""
        v = rattle_velocity
        f = force_demand
        if v != v or f != f:
            return 0.0
        if f * v > 0.0 or f == 0.0 or v == 0.0:
            # active demand, no demand, or no velocity (no current makes any force at v = 0):
            # the softest setting is the closest
            return 0.0
        demand = -f if f < 0.0 else f
        vel = self._vel  # _cell inlined: this runs 4x per control cycle
        if v <= vel[0]:
            j, w = 0, 0.0
        elif v >= vel[-1]:
            j, w = self._nv - 2, 1.0
        else:
            j = bisect_right(vel, v) - 1
            w = (v - vel[j]) * self._inv_dv[j]
        a = self._abs_cols[j]
        b = self._abs_cols[j + 1]
        f_lo = a[0] + w * (b[0] - a[0])
        if demand <= f_lo:
            return 0.0
        top = len(a) - 1
        f_hi = a[top] + w * (b[top] - a[top])
        if demand >= f_hi:
            return self.i_max
        # |F| is non-decreasing in current in every column (checked at load) and the column
        # pair has one sign (0 is on the velocity grid), so the interpolated column is too and
        # lies between the two: its crossing of the demand is bracketed by theirs (two C
        # bisections), usually one cell apart; bisect what is left.
        ka = bisect_right(a, demand)
        kb = bisect_right(b, demand)
        lo = (ka if ka < kb else kb) - 1
        hi = ka if ka > kb else kb
        if lo > 0:
            f_lo = a[lo] + w * (b[lo] - a[lo])
        else:
            lo = 0
        if hi < top:
            f_hi = a[hi] + w * (b[hi] - a[hi])
        else:
            hi = top
        while hi - lo > 1:
            mid = (lo + hi) >> 1
            fm = a[mid] + w * (b[mid] - a[mid])
            if fm <= demand:
                lo = mid
                f_lo = fm
            else:
                hi = mid
                f_hi = fm
        cur = self._cur
        if f_hi <= f_lo:
            return cur[hi]
        i = cur[lo] + (demand - f_lo) / (f_hi - f_lo) * (cur[hi] - cur[lo])
        # rounding may land a hair outside [cur[lo], cur[hi]]; the contract is [0, i_max]
        return i if 0.0 <= i <= self.i_max else (0.0 if not i > 0.0 else self.i_max)


def _float_array(value: Any, source: str, field: str, *, ndim: int) -> FloatArray:
    if isinstance(value, np.ndarray):
        if value.dtype == bool or not np.issubdtype(value.dtype, np.number):
            raise DamperMapError(f"{source}: {field}: must contain numbers")
        arr = np.array(value, dtype=float)
    else:
        arr = np.array(_numbers(value, source, field, ndim), dtype=float)
    if arr.ndim != ndim:
        shape = (
            "a list of numbers" if ndim == 1 else "a list of rows (one list of numbers per current)"
        )
        raise DamperMapError(f"{source}: {field}: must be {shape}")
    bad = np.argwhere(~np.isfinite(arr))
    if bad.size:
        idx = "".join(f"[{int(x)}]" for x in bad[0])
        raise DamperMapError(
            f"{source}: {field}{idx}: must be a finite number (got {arr[tuple(bad[0])]})"
        )
    return arr


def _numbers(value: Any, source: str, field: str, ndim: int) -> Any:
    """Nested lists of real numbers (not bools, not strings) -> the same nesting as floats."""
    if ndim == 0:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise DamperMapError(f"{source}: {field}: must be a number (got {value!r})")
        return float(value)
    if not isinstance(value, list | tuple):
        what = (
            "a list of numbers" if ndim == 1 else "a list of rows (one list of numbers per current)"
        )
        raise DamperMapError(f"{source}: {field}: must be {what} (got {type(value).__name__})")
    if len(value) == 0:
        raise DamperMapError(f"{source}: {field}: must not be empty")
    rows = [_numbers(x, source, f"{field}[{k}]", ndim - 1) for k, x in enumerate(value)]
    if ndim == 2:
        n = len(rows[0])
        for k, r in enumerate(rows):
            if len(r) != n:
                raise DamperMapError(
                    f"{source}: {field}[{k}]: has {len(r)} values, row 0 has {n} (rows must match)"
                )
    return rows


def _validate(v: FloatArray, i: FloatArray, f: FloatArray, source: str) -> None:
    def fail(field: str, msg: str) -> None:
        raise DamperMapError(f"{source}: {field}: {msg}")

    if len(v) < 3:
        fail("velocity_grid", f"needs at least 3 points (negative, 0, positive), got {len(v)}")
    steps = np.diff(v)
    if np.any(steps <= 0):
        k = int(np.argmax(steps <= 0))
        fail(
            f"velocity_grid[{k + 1}]",
            f"must be strictly increasing ({v[k]:g} then {v[k + 1]:g})",
        )
    if not (v[0] < 0.0 < v[-1]):
        fail(
            "velocity_grid",
            f"must cover negative and positive velocities (got {v[0]:g}..{v[-1]:g})",
        )
    if not np.any(v == 0.0):
        fail("velocity_grid", "must contain 0.0 exactly (the force is zero there)")
    if np.any(steps < MIN_VELOCITY_STEP):
        k = int(np.argmax(steps < MIN_VELOCITY_STEP))
        fail(
            f"velocity_grid[{k + 1}]",
            f"step {v[k + 1] - v[k]:g} m/s from {v[k]:g} is degenerate (steps must be >= "
            f"{MIN_VELOCITY_STEP:g} m/s)",
        )
    if np.any(np.abs(v) > MAX_ABS_VELOCITY):
        k = int(np.argmax(np.abs(v) > MAX_ABS_VELOCITY))
        fail(f"velocity_grid[{k}]", f"{v[k]:g} m/s is beyond +-{MAX_ABS_VELOCITY:g} m/s")
    if np.any(i < 0):
        k = int(np.argmax(i < 0))
        fail(f"current_grid[{k}]", f"negative current {i[k]:g} A (currents are >= 0)")
    if len(i) < 2:
        fail("current_grid", f"needs at least 2 currents, got {len(i)}")
    if i[0] != 0.0:
        fail("current_grid[0]", f"must start at 0 A (got {i[0]:g})")
    csteps = np.diff(i)
    if np.any(csteps <= 0):
        k = int(np.argmax(csteps <= 0))
        fail(
            f"current_grid[{k + 1}]",
            f"must be strictly increasing ({i[k]:g} then {i[k + 1]:g})",
        )
    if np.any(csteps < MIN_CURRENT_STEP):
        k = int(np.argmax(csteps < MIN_CURRENT_STEP))
        fail(
            f"current_grid[{k + 1}]",
            f"step {i[k + 1] - i[k]:g} A from {i[k]:g} is degenerate (steps must be >= "
            f"{MIN_CURRENT_STEP:g} A)",
        )
    if i[-1] > MAX_CURRENT:
        fail(f"current_grid[{len(i) - 1}]", f"{i[-1]:g} A is beyond {MAX_CURRENT:g} A")
    if f.shape != (len(i), len(v)):
        fail(
            "force",
            f"shape {f.shape[0]}x{f.shape[1]} does not match current_grid x velocity_grid "
            f"({len(i)}x{len(v)}): one row per current, one value per velocity",
        )
    if np.any(np.abs(f) > MAX_ABS_FORCE):
        k, j = (int(x) for x in np.argwhere(np.abs(f) > MAX_ABS_FORCE)[0])
        fail(f"force[{k}][{j}]", f"{f[k, j]:g} N is beyond +-{MAX_ABS_FORCE:g} N")
    wrong = f * v[None, :] > 0.0
    if np.any(wrong):
        k, j = (int(x) for x in np.argwhere(wrong)[0])
        fail(
            f"force[{k}][{j}]",
            f"{f[k, j]:g} N has the sign of the velocity {v[j]:g} m/s (the damper force must "
            "oppose the rattle velocity: Fd <= 0 for v > 0)",
        )
    zero_col = f[:, v == 0.0]
    if np.any(zero_col != 0.0):
        k = int(np.argwhere(zero_col != 0.0)[0][0])
        j = int(np.argmax(v == 0.0))
        fail(f"force[{k}][{j}]", f"must be 0 at velocity 0 (got {f[k, j]:g} N)")
    mag = np.abs(f)
    dec = np.diff(mag, axis=0) < 0.0
    if np.any(dec):
        k, j = (int(x) for x in np.argwhere(dec)[0])
        fail(
            f"force[{k + 1}][{j}]",
            f"|force| must not decrease with current: at {v[j]:g} m/s it goes from "
            f"{mag[k, j]:g} N at {i[k]:g} A to {mag[k + 1, j]:g} N at {i[k + 1]:g} A",
        )
