"""From extrema points to the damper map ``Fd(v, i)`` (thesis section 5.3, Fig 5.5/5.6).

Per current level the ``(v, Fd)`` extrema points are

1. binned by velocity on each side of zero (equal-count bins, so the knots sit where the data
   is) and averaged, which takes out the point-to-point noise;
2. made monotone (Fd non-increasing in v, the damper never pushes with the velocity) by a
   weighted pool-adjacent-violators pass per side, and clipped to the passive sign;
3. joined through the origin by a PCHIP (:class:`scipy.interpolate.PchipInterpolator`): a
   smooth, shape-preserving curve that stays monotone between monotone knots, so no overshoot
   between peaks. Outside its covered range a curve continues parallel to a lower current
   that covers more (:func:`force_table`), or linearly for the lowest one.

The map then tabulates every curve on one velocity grid. :func:`check_curves` gives the
reasons to refuse a fit: too few extrema, too little velocity coverage, force not increasing with
current.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt
from scipy.interpolate import PchipInterpolator

from semiactive.calibration.extrema import ExtremaPoints

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True)
class FitSettings:
    """Tunables of the fit and its acceptance checks (CLI flags of ``calibrate fit``)."""

    min_extrema: int = 12
    """Fewest extrema points per current level (both sides together)."""
    min_extrema_per_side: int = 4
    """Fewest extrema points per current level on each side of zero velocity."""
    min_coverage: float = 0.1
    """Smallest largest-|v| that the extrema must reach on each side, per current [m/s]."""
    bins_per_side: int = 8
    """Velocity bins per side (fewer when there are fewer than 2 points per bin)."""
    monotone_tolerance: float = 0.03
    """Allowed drop of |Fd| from one current to the next, as a fraction of the force scale."""
    velocity_points: int = 81
    """Points of the map's velocity grid (odd, so 0 is on it)."""
    velocity_max: float | None = None
    """Half-width of the velocity grid [m/s]; default: the largest covered |v|."""


def pava_nonincreasing(y: npt.ArrayLike, weight: npt.ArrayLike) -> FloatArray:
    """Weighted least-squares non-increasing fit to ``y`` (pool adjacent violators)."""
    values: list[float] = []
    weights: list[float] = []
    sizes: list[int] = []
    for yi, wi in zip(np.asarray(y, dtype=float), np.asarray(weight, dtype=float), strict=True):
        values.append(float(yi))
        weights.append(float(wi))
        sizes.append(1)
        while len(values) > 1 and values[-2] < values[-1]:
            w = weights[-2] + weights[-1]
            values[-2] = (values[-2] * weights[-2] + values[-1] * weights[-1]) / w
            weights[-2] = w
            sizes[-2] += sizes[-1]
            del values[-1], weights[-1], sizes[-1]
    return np.repeat(np.asarray(values), sizes)


def _bin_side(v: FloatArray, f: FloatArray, bins: int) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Equal-count bins over |v|: mean velocity, mean force and count per bin (|v| ascending)."""
    order = np.argsort(np.abs(v))
    n = int(order.size)
    nb = max(1, min(bins, n // 2)) if n else 0
    groups = [g for g in np.array_split(order, nb) if g.size] if nb else []
    vb = np.asarray([v[g].mean() for g in groups], dtype=float)
    fb = np.asarray([f[g].mean() for g in groups], dtype=float)
    nc = np.asarray([g.size for g in groups], dtype=float)
    return vb, fb, nc


@dataclass
class CurrentCurve:
    """The fitted characteristic at one current level."""

    current: float
    """Current level [A] (mean of the steps' measured currents; 0 for the lowest level)."""
    points: ExtremaPoints
    """The extrema points the curve was fitted to."""
    knots_velocity: FloatArray
    knots_force: FloatArray
    mirrored_side: str | None = None
    """'positive'/'negative' when that side had no points and was mirrored (``--force``)."""
    _pchip: PchipInterpolator = field(init=False, repr=False)

    def __post_init__(self) -> None:
        self._pchip = PchipInterpolator(self.knots_velocity, self.knots_force, extrapolate=False)

    @property
    def count(self) -> int:
        return self.points.count

    @property
    def count_positive(self) -> int:
        return int(np.count_nonzero(self.points.velocity > 0))

    @property
    def count_negative(self) -> int:
        return int(np.count_nonzero(self.points.velocity < 0))

    @property
    def covered(self) -> tuple[float, float]:
        """Velocity range spanned by the extrema points [m/s] (0 included)."""
        v = self.points.velocity
        if v.size == 0:
            return (0.0, 0.0)
        return (min(0.0, float(v.min())), max(0.0, float(v.max())))

    def force(self, velocity: npt.ArrayLike) -> FloatArray:
        """Fitted Fd [N] at ``velocity`` [m/s]: PCHIP inside the knots, linear outside.

        The linear continuation uses the slope over the outer half of each side's knots (the
        post-yield, viscous part); :func:`force_table` prefers the shape of a better-covered
        lower current where there is one.
        """
        v = np.asarray(velocity, dtype=float)
        kv, kf = self.knots_velocity, self.knots_force
        out = np.asarray(self._pchip(np.clip(v, kv[0], kv[-1])), dtype=float)
        lo_slope = min(0.0, _outer_slope(kv, kf, first=True))
        hi_slope = min(0.0, _outer_slope(kv, kf, first=False))
        out = np.where(v < kv[0], kf[0] + lo_slope * (v - kv[0]), out)
        return np.where(v > kv[-1], kf[-1] + hi_slope * (v - kv[-1]), out)

    def residual_rms(self) -> float:
        """RMS of (point force - curve force) over the extrema points [N]."""
        if self.count == 0:
            return float("nan")
        r = self.points.force - self.force(self.points.velocity)
        return float(np.sqrt(np.mean(r * r)))

    def relative_residual(self) -> float:
        """:meth:`residual_rms` over the RMS of the point forces."""
        if self.count == 0:
            return float("nan")
        scale = float(np.sqrt(np.mean(self.points.force**2)))
        return self.residual_rms() / scale if scale > 0 else float("nan")


def _outer_slope(kv: FloatArray, kf: FloatArray, *, first: bool) -> float:
    """Secant slope from the outermost knot of one side to the knot nearest half its reach."""
    if first:
        edge = 0
        mid = int(np.argmin(np.abs(kv - 0.5 * kv[0])))
    else:
        edge = kv.size - 1
        mid = int(np.argmin(np.abs(kv - 0.5 * kv[-1])))
    if mid == edge:
        mid = edge + 1 if first else edge - 1
    return float((kf[edge] - kf[mid]) / (kv[edge] - kv[mid]))


def fit_curve(current: float, points: ExtremaPoints, bins_per_side: int = 8) -> CurrentCurve:
    """Binned, monotone, origin-anchored PCHIP through one level's extrema (module doc).

    A side without any point is mirrored from the other (recorded in ``mirrored_side``); with
    no point at all there is nothing to fit and ``ValueError`` is raised.
    """
    v, f = points.velocity, points.force
    pos, neg = v > 0, v < 0
    if not pos.any() and not neg.any():
        raise ValueError(f"no extrema at {current:g} A")
    vp, fp, wp = _bin_side(v[pos], f[pos], bins_per_side)
    vn, fn, wn = _bin_side(v[neg], f[neg], bins_per_side)
    mirrored: str | None = None
    if vp.size == 0:
        vp, fp, wp, mirrored = -vn, -fn, wn, "positive"
    elif vn.size == 0:
        vn, fn, wn, mirrored = -vp, -fp, wp, "negative"
    # velocity ascending across both sides; the origin is fixed afterwards
    kv = np.concatenate((vn[::-1], [0.0], vp))
    kf = np.concatenate((fn[::-1], [0.0], fp))
    kw = np.concatenate((wn[::-1], [0.0], wp))
    n_neg = vn.size
    kf_neg = np.maximum(pava_nonincreasing(kf[:n_neg], kw[:n_neg]), 0.0)
    kf_pos = np.minimum(pava_nonincreasing(kf[n_neg + 1 :], kw[n_neg + 1 :]), 0.0)
    kf = np.concatenate((kf_neg, [0.0], kf_pos))
    keep = np.concatenate(([True], np.diff(kv) > 1e-9))
    return CurrentCurve(float(current), points, kv[keep], kf[keep], mirrored)


def check_curves(curves: Sequence[CurrentCurve], settings: FitSettings) -> list[str]:
    """Every reason to refuse this fit, one sentence each (empty = good)."""
    problems: list[str] = []
    for c in curves:
        name = f"{c.current:.2f} A"
        if (
            c.count < settings.min_extrema
            or min(c.count_positive, c.count_negative) < settings.min_extrema_per_side
        ):
            problems.append(
                f"current step {name}: too few extrema ({c.count_positive} at positive and "
                f"{c.count_negative} at negative velocity; need {settings.min_extrema} in all and "
                f"{settings.min_extrema_per_side} per side): pitch harder or longer, or lower "
                "--min-velocity"
            )
        lo, hi = c.covered
        if min(-lo, hi) < settings.min_coverage:
            problems.append(
                f"current step {name}: too little velocity coverage ({lo:+.3f}..{hi:+.3f} m/s; "
                f"need at least ±{settings.min_coverage:g} m/s): harsher pitching manoeuvres"
            )
    ordered = sorted(curves, key=lambda c: c.current)
    for a, b in itertools.pairwise(ordered):
        worst = _worst_drop(a, b, settings.monotone_tolerance)
        if worst is not None:
            v, fa, fb = worst
            problems.append(
                f"force not increasing with current: at {v:+.3f} m/s |Fd| is {fb:.0f} N at "
                f"{b.current:.2f} A but {fa:.0f} N at {a.current:.2f} A (allowed drop "
                f"{settings.monotone_tolerance:.0%} of the force scale)"
            )
    return problems


def _worst_drop(
    a: CurrentCurve, b: CurrentCurve, tolerance: float
) -> tuple[float, float, float] | None:
    """Largest drop of |Fd| from level ``a`` to the higher level ``b`` beyond the tolerance."""
    alo, ahi = a.covered
    blo, bhi = b.covered
    grid = np.concatenate(
        (np.linspace(max(alo, blo), 0.0, 40, endpoint=False), np.linspace(min(ahi, bhi), 0, 40))
    )
    grid = grid[grid != 0.0]
    if grid.size == 0:
        return None
    fa, fb = np.abs(a.force(grid)), np.abs(b.force(grid))
    scale = float(fa.max())
    drop = fa - fb - tolerance * scale
    k = int(np.argmax(drop))
    if drop[k] <= 0.0:
        return None
    return float(grid[k]), float(fa[k]), float(fb[k])


def velocity_grid(curves: Sequence[CurrentCurve], settings: FitSettings) -> FloatArray:
    """Symmetric uniform grid through 0, half-width ``velocity_max`` or the largest coverage."""
    vmax = settings.velocity_max
    if vmax is None:
        reach = max(max(-c.covered[0], c.covered[1]) for c in curves)
        vmax = max(0.05, float(np.ceil(reach / 0.05 - 1e-9) * 0.05))
    n = settings.velocity_points | 1
    grid = np.linspace(-vmax, vmax, n)
    grid[n // 2] = 0.0
    return np.round(grid, 6)


def force_table(curves: Sequence[CurrentCurve], grid: FloatArray) -> tuple[FloatArray, float]:
    """Forces [n_current, n_velocity] of the curves (current ascending) on ``grid``.

    Beyond the knots of a current (the stiffer the damper, the smaller the speeds the
    manoeuvre reaches) the row continues parallel to the nearest lower current whose data
    reaches further: its force increments are added to this current's edge force. That keeps
    the MR shape (yield, then viscous) instead of extrapolating the steep knee, and keeps |Fd|
    ordered in current. The lowest current continues linearly (:meth:`CurrentCurve.force`).

    The table is then made passive (sign opposing v, 0 at v = 0) and |Fd| non-decreasing in
    current (running maximum over current), which the inverse map needs; the second value is
    the largest change that made [N] (0 for a fit that passed :func:`check_curves` cleanly).
    """
    ordered = sorted(curves, key=lambda c: c.current)
    rows: list[FloatArray] = []
    for k, c in enumerate(ordered):
        row = c.force(grid)
        for edge, beyond in (
            (float(c.knots_velocity[-1]), grid > c.knots_velocity[-1]),
            (float(c.knots_velocity[0]), grid < c.knots_velocity[0]),
        ):
            further = [
                j
                for j in range(k)
                if (
                    ordered[j].knots_velocity[-1] > edge
                    if edge > 0
                    else ordered[j].knots_velocity[0] < edge
                )
            ]
            if further and beyond.any():
                donor = rows[further[-1]]
                base = float(np.interp(edge, grid, donor))
                row[beyond] = float(c.force(np.asarray(edge))) + donor[beyond] - base
        rows.append(row)
    table = np.vstack(rows)
    sign = -np.sign(grid)[None, :]
    mag = np.maximum(table * sign, 0.0)
    mono = np.maximum.accumulate(mag, axis=0)
    adjust = float(np.max(mono - mag)) if mag.size else 0.0
    out = np.asarray(mono * sign, dtype=float) + 0.0
    out[:, grid == 0.0] = 0.0
    return out, adjust
