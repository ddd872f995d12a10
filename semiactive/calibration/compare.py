"""Compare two damper maps: force differences per current over their common velocity range."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from semiactive.control.damper_map import DamperMap
from semiactive.errors import UserError

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True)
class CurrentDiff:
    current: float
    """[A]"""
    rms: float
    """RMS of Fd_B - Fd_A over the common velocity range [N]."""
    max_abs: float
    """Largest |Fd_B - Fd_A| [N]."""
    at_velocity: float
    """Velocity of the largest difference [m/s]."""
    relative_rms: float
    """``rms`` over the RMS of Fd_A (nan if map A is 0 there)."""


@dataclass(frozen=True)
class MapDiff:
    velocity: FloatArray
    """Common velocity grid [m/s]."""
    currents: FloatArray
    """Currents compared [A]: both maps' grids within the common range."""
    force_a: FloatArray
    force_b: FloatArray
    """[n_current, n_velocity] forces [N] of each map (bilinear, as the daemon evaluates)."""
    rows: list[CurrentDiff]

    @property
    def rms(self) -> float:
        d = self.force_b - self.force_a
        return float(np.sqrt(np.mean(d * d)))

    @property
    def max_abs(self) -> float:
        return float(np.max(np.abs(self.force_b - self.force_a)))


def diff_maps(a: DamperMap, b: DamperMap, n_velocity: int = 201) -> MapDiff:
    """Evaluate both maps on a common grid (velocity and current ranges both cover)."""
    vlo = max(float(a.velocity_grid[0]), float(b.velocity_grid[0]))
    vhi = min(float(a.velocity_grid[-1]), float(b.velocity_grid[-1]))
    imax = min(a.i_max, b.i_max)
    if not vlo < 0.0 < vhi:
        raise UserError(f"{a.source} and {b.source}: no common velocity range to compare")
    v = np.linspace(vlo, vhi, n_velocity)
    cur = np.union1d(a.current_grid, b.current_grid)
    cur = cur[cur <= imax + 1e-9]
    fa = a.forces(v[None, :], cur[:, None])
    fb = b.forces(v[None, :], cur[:, None])
    rows = []
    for k, c in enumerate(cur):
        d = fb[k] - fa[k]
        j = int(np.argmax(np.abs(d)))
        ref = float(np.sqrt(np.mean(fa[k] ** 2)))
        rms = float(np.sqrt(np.mean(d * d)))
        rows.append(
            CurrentDiff(
                float(c), rms, float(abs(d[j])), float(v[j]), rms / ref if ref > 0 else np.nan
            )
        )
    return MapDiff(v, cur, fa, fb, rows)


def diff_table(d: MapDiff, name_a: str, name_b: str) -> str:
    """Human-readable table of :func:`diff_maps` (one line per current)."""
    lines = [
        f"A = {name_a}",
        f"B = {name_b}",
        f"common range {d.velocity[0]:+.3f}..{d.velocity[-1]:+.3f} m/s, "
        f"0..{d.currents[-1]:g} A; difference = B - A",
        f"{'current [A]':>11}  {'RMS [N]':>9}  {'RMS [%]':>8}  {'max [N]':>9}  {'at [m/s]':>9}",
    ]
    for r in d.rows:
        pct = "-" if np.isnan(r.relative_rms) else f"{100 * r.relative_rms:.1f}"
        lines.append(
            f"{r.current:11.3f}  {r.rms:9.1f}  {pct:>8}  {r.max_abs:9.1f}  {r.at_velocity:+9.3f}"
        )
    lines.append(f"{'all':>11}  {d.rms:9.1f}  {'':>8}  {d.max_abs:9.1f}")
    return "\n".join(lines)
