"""Recorded runs in, damper map out: the whole of thesis section 5.3 in one call.

:func:`calibrate` decodes each log (:mod:`~semiactive.calibration.signals`), computes suspension
velocity and Eq 5.2 damping force per corner (:mod:`~semiactive.calibration.forces`), cuts the
log into constant-current steps from the amplifier's measured current
(:mod:`~semiactive.calibration.segment`), takes the velocity/force extrema of every step
(:mod:`~semiactive.calibration.extrema`), pools them per current level over corners, steps and
logs, and fits and checks the map (:mod:`~semiactive.calibration.fit`). It writes nothing: the
CLI decides from :attr:`Calibration.problems` whether the map may be saved.
"""

from __future__ import annotations

import datetime as _dt
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from semiactive import __version__
from semiactive.calibration.extrema import ExtremaPoints, find_extrema, zero_phase_lowpass
from semiactive.calibration.fit import (
    CurrentCurve,
    FitSettings,
    check_curves,
    fit_curve,
    force_table,
    velocity_grid,
)
from semiactive.calibration.forces import (
    StaticMode,
    StaticReference,
    corner_series,
    static_reference,
)
from semiactive.calibration.segment import group_currents, nearest_level, segment_current
from semiactive.calibration.signals import LogSignals, read_log_signals
from semiactive.config import CORNERS, Config
from semiactive.control.damper_map import DamperMap
from semiactive.errors import UserError
from semiactive.recording import RecordedFrame


class CalibrationError(UserError):
    """The logs cannot give a map at all (no 0 A step, a single current, ...)."""


@dataclass(frozen=True)
class FitOptions:
    """Everything ``calibrate fit`` can tune (CLI flags); defaults suit the shipped plan."""

    settings: FitSettings = field(default_factory=FitSettings)
    corners: tuple[str, ...] = CORNERS
    """Corners whose damper is calibrated (pooled into one map)."""
    current_tolerance: float = 0.1
    """Half-width of a constant-current band and the level clustering distance [A]."""
    min_step_seconds: float = 2.0
    """Shortest constant-current step used [s]."""
    settle_seconds: float = 0.5
    """Cut from both ends of each step [s]."""
    min_velocity: float = 0.02
    """Smallest |velocity| and prominence of an extremum [m/s]."""
    extrema_window: float = 0.01
    """Largest distance between a velocity extremum and its force extremum [s]."""
    smooth_hz: float = 8.0
    """Zero-phase low-pass on velocity and force before picking extrema [Hz]."""
    static: StaticMode = "auto"
    allow_truncated: bool = False
    """Read a truncated MCAP up to its last complete chunk instead of refusing it."""


@dataclass
class StepReport:
    corner: str
    current: float
    start: float
    end: float
    extrema: int
    level: float = 0.0


@dataclass
class LogReport:
    """Provenance of one input log."""

    path: Path
    sha256: str
    size: int
    time_range: tuple[float, float]
    samples: dict[str, int]
    decode: dict[str, Any]
    static: StaticReference
    steps: list[StepReport]

    def as_dict(self) -> dict[str, Any]:
        return {
            "file": str(self.path),
            "sha256": self.sha256,
            "bytes": self.size,
            "time_range": [round(self.time_range[0], 4), round(self.time_range[1], 4)],
            "samples": self.samples,
            "frames": self.decode,
            "static_reference": self.static.as_dict(),
            "steps": [
                {
                    "corner": s.corner,
                    "current": round(s.current, 4),
                    "level": round(s.level, 3),
                    "time_range": [round(s.start, 3), round(s.end, 3)],
                    "extrema": s.extrema,
                }
                for s in self.steps
            ],
        }


@dataclass
class Calibration:
    """The fitted map and everything said about it."""

    dmap: DamperMap
    curves: list[CurrentCurve]
    logs: list[LogReport]
    problems: list[str]
    """Reasons to refuse the fit (empty = good); ``--force`` writes them as warnings."""
    notes: list[str]
    """Things worth knowing that are no reason to refuse (always written as warnings)."""
    provenance: dict[str, Any]
    fit_quality: dict[str, Any]
    corner_points: dict[tuple[str, float], ExtremaPoints]

    @property
    def warnings(self) -> list[str]:
        return [*self.problems, *self.notes]


ProgressFn = Callable[[Iterable[RecordedFrame], int | None, str], Iterable[RecordedFrame]]


def _level_key(current: float) -> str:
    return f"{current:g}"


def calibrate(
    paths: Sequence[str | Path],
    cfg: Config,
    db: Any,
    options: FitOptions | None = None,
    *,
    progress: ProgressFn | None = None,
) -> Calibration:
    """Fit a damper map to the logs (module doc); raises UserError for unusable input."""
    opt = options or FitOptions()
    if not paths:
        raise CalibrationError("no log files given")
    unknown = [c for c in opt.corners if c not in CORNERS]
    if unknown:
        raise CalibrationError(f"--corners: unknown corner {unknown[0]!r} (fl, fr, rl, rr)")
    logs: list[LogReport] = []
    collected: list[tuple[str, float, ExtremaPoints, StepReport]] = []
    for path in paths:
        signals = read_log_signals(
            path, db, cfg.safety, allow_truncated=opt.allow_truncated, progress=progress
        )
        report, pieces = _process_log(signals, cfg, opt)
        logs.append(report)
        collected.extend(pieces)
    if not collected:
        raise CalibrationError(
            "no constant-current step found in "
            + ", ".join(str(p) for p in paths)
            + f" (steps must hold the measured current within ±{opt.current_tolerance:g} A "
            f"for at least {opt.min_step_seconds + 2 * opt.settle_seconds:g} s)"
        )
    levels = group_currents([c for _, c, _, _ in collected], opt.current_tolerance)
    if levels[0] > opt.current_tolerance:
        raise CalibrationError(
            f"the lowest current step is {levels[0]:.2f} A: the map needs a 0 A step (its "
            "inverse falls back to 0 A); include 0 A in the plan (--currents 0:...)"
        )
    if len(levels) < 2:
        raise CalibrationError(
            f"only one current level ({levels[0]:.2f} A) in the logs: a map needs at least two"
        )
    levels = [0.0] + [round(c, 3) for c in levels[1:]]
    per_level: dict[int, list[ExtremaPoints]] = {k: [] for k in range(len(levels))}
    corner_points: dict[tuple[str, float], list[ExtremaPoints]] = {}
    for corner, current, pts, step in collected:
        k = nearest_level(current, levels)
        step.level = levels[k]
        per_level[k].append(pts)
        corner_points.setdefault((corner, levels[k]), []).append(pts)
    problems: list[str] = []
    notes: list[str] = []
    curves: list[CurrentCurve] = []
    for k, level in enumerate(levels):
        pts = ExtremaPoints.concatenate(per_level[k])
        if pts.count == 0:
            problems.append(
                f"current step {level:.2f} A: no extrema at all (no suspension movement above "
                f"{opt.min_velocity:g} m/s): this level is left out of the map"
            )
            continue
        curve = fit_curve(level, pts, opt.settings.bins_per_side)
        if curve.mirrored_side:
            notes.append(
                f"current {level:.2f} A: no extrema at {curve.mirrored_side} velocity; that "
                "side is the mirror image of the other"
            )
        curves.append(curve)
    if not curves or curves[0].current != 0.0 or len(curves) < 2:
        raise CalibrationError("; ".join(problems) or "too few current levels with extrema")
    problems.extend(check_curves(curves, opt.settings))
    grid = velocity_grid(curves, opt.settings)
    table, adjust = force_table(curves, grid)
    if adjust > 0.5:
        notes.append(
            f"|Fd| made non-decreasing in current (largest change {adjust:.0f} N) so the inverse "
            "map is unique"
        )
    reach = max(max(-c.covered[0], c.covered[1]) for c in curves)
    if grid[-1] > reach + 1e-6:
        notes.append(
            f"velocity grid ±{grid[-1]:g} m/s extends beyond the covered ±{reach:.3f} m/s "
            "(linear extrapolation there)"
        )
    currents = np.asarray([c.current for c in curves])
    dmap = DamperMap(grid, currents, table, source="calibrate fit")
    merged = {key: ExtremaPoints.concatenate(v) for key, v in corner_points.items()}
    fit_quality = _fit_quality(curves, merged, opt, adjust, grid)
    provenance = _provenance(logs, cfg, opt)
    return Calibration(dmap, curves, logs, problems, notes, provenance, fit_quality, merged)


def _process_log(
    signals: LogSignals, cfg: Config, opt: FitOptions
) -> tuple[LogReport, list[tuple[str, float, ExtremaPoints, StepReport]]]:
    static = static_reference(signals, cfg.vehicle, opt.static)
    series = corner_series(signals, cfg.vehicle, cfg.controller.estimator, static)
    pieces: list[tuple[str, float, ExtremaPoints, StepReport]] = []
    steps_out: list[StepReport] = []
    dt = float(np.median(np.diff(series[0].time)))
    smoothed = [
        (
            s,
            zero_phase_lowpass(s.rattle_velocity, opt.smooth_hz, dt),
            zero_phase_lowpass(s.damper_force, opt.smooth_hz, dt),
        )
        for s in series
    ]
    for corner in opt.corners:
        k = [str(c) for c in CORNERS].index(corner)
        steps = segment_current(
            signals.current.time,
            signals.current.values[:, k],
            tolerance=opt.current_tolerance,
            min_duration=opt.min_step_seconds,
            settle=opt.settle_seconds,
        )
        for step in steps:
            found = []
            for s, v, f in smoothed:
                if s.corner != corner:
                    continue
                sel = (s.time >= max(step.start, s.valid_from)) & (s.time <= step.end)
                if np.count_nonzero(sel) < 3:
                    continue
                found.append(
                    find_extrema(
                        s.time[sel],
                        v[sel],
                        f[sel],
                        min_velocity=opt.min_velocity,
                        window=opt.extrema_window,
                    )
                )
            pts = ExtremaPoints.concatenate(found)
            rep = StepReport(corner, step.current, step.start, step.end, pts.count)
            steps_out.append(rep)
            pieces.append((corner, step.current, pts, rep))
    spans = [s.span() for s in signals.streams().values()]
    report = LogReport(
        signals.path,
        signals.sha256,
        signals.path.stat().st_size,
        (min(a for a, _ in spans), max(b for _, b in spans)),
        {name: s.count for name, s in signals.streams().items()},
        signals.stats.as_dict(),
        static,
        steps_out,
    )
    return report, pieces


def _rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(x * x))) if x.size else float("nan")


def _fit_quality(
    curves: list[CurrentCurve],
    corner_points: dict[tuple[str, float], ExtremaPoints],
    opt: FitOptions,
    adjust: float,
    grid: np.ndarray,
) -> dict[str, Any]:
    per_corner: dict[str, dict[str, float]] = {}
    for (corner, level), pts in sorted(corner_points.items()):
        curve = next((c for c in curves if c.current == level), None)
        if curve is None or pts.count == 0:
            continue
        r = pts.force - curve.force(pts.velocity)
        per_corner.setdefault(corner, {})[_level_key(level)] = round(_rms(r), 1)
    reach_lo = min(c.covered[0] for c in curves)
    reach_hi = max(c.covered[1] for c in curves)
    return {
        "method": (
            "thesis section 5.3: Eq 5.2 damping force and estimator rattle velocity, local "
            "extrema per constant-current step (zero-phase "
            f"{opt.smooth_hz:g} Hz smoothing), {opt.settings.bins_per_side} equal-count bins "
            "per side, monotone (PAVA), PCHIP through the origin"
        ),
        "residual_rms": {_level_key(c.current): round(c.residual_rms(), 1) for c in curves},
        "residual_rms_relative": {
            _level_key(c.current): round(c.relative_residual(), 4) for c in curves
        },
        "velocity_range": [round(reach_lo, 4), round(reach_hi, 4)],
        "velocity_range_per_current": {
            _level_key(c.current): [round(c.covered[0], 4), round(c.covered[1], 4)] for c in curves
        },
        "extrema_per_current": {
            _level_key(c.current): {"negative": c.count_negative, "positive": c.count_positive}
            for c in curves
        },
        "residual_rms_per_corner": per_corner,
        "monotone_adjustment_max": round(adjust, 1),
        "velocity_grid_half_width": float(grid[-1]),
    }


def _provenance(logs: list[LogReport], cfg: Config, opt: FitOptions) -> dict[str, Any]:
    s = opt.settings
    return {
        "created": _dt.datetime.now(_dt.UTC).replace(microsecond=0).isoformat(),
        "tool": f"semiactive {__version__} calibrate fit",
        "vehicle": cfg.vehicle.name,
        "config": cfg.source,
        "corners": list(opt.corners),
        "inputs": [log.as_dict() for log in logs],
        "options": {
            "current_tolerance": opt.current_tolerance,
            "min_step_seconds": opt.min_step_seconds,
            "settle_seconds": opt.settle_seconds,
            "min_velocity": opt.min_velocity,
            "extrema_window": opt.extrema_window,
            "smooth_hz": opt.smooth_hz,
            "static_load": opt.static,
            "min_extrema": s.min_extrema,
            "min_extrema_per_side": s.min_extrema_per_side,
            "min_coverage": s.min_coverage,
            "bins_per_side": s.bins_per_side,
            "monotone_tolerance": s.monotone_tolerance,
            "velocity_points": s.velocity_points,
            "velocity_max": s.velocity_max,
            "allow_truncated": opt.allow_truncated,
        },
    }
