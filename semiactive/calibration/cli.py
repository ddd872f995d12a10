"""``semiactive calibrate``: plan a calibration run, fit the damper map, plot and compare maps.

Thesis section 5.3; the workflow is in docs/calibration.md. Exit codes: 0 done, 2 bad input
(file, flag, log), 3 the fit was refused by its checks (nothing written; ``--force`` writes).
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import Any, TypeVar

from semiactive.cli_args import count, non_negative_float, positive_float
from semiactive.errors import UserError

T = TypeVar("T")

EPILOG_FIT = """\
Reads the daemon's MCAP logs (or python-can logs: candump .log, .asc, .blf), decodes them with
the config's DBC (bad CRCs/counters are rejected and counted), computes the damping force of each
corner by thesis Eq 5.2 and the suspension velocity by the Fig 4.5 estimator, cuts the log into
constant-current steps from the measured amplifier current, and fits a monotone PCHIP through the
velocity/force extrema of each current. The fit is refused (exit 3, nothing written) when a
current has too few extrema or too little velocity coverage, or the force does not increase
with current; --force writes it anyway with the reasons under `warnings:`.
"""


class FitRefused(UserError):
    """The fit failed its checks; ``str()`` lists why."""

    exit_code = 3


def register(sub: Any) -> None:
    """Add ``calibrate plan|fit|plot|diff`` to the top-level parser."""
    from semiactive.calibration.plan import (
        DEFAULT_CURRENTS,
        DEFAULT_QUIET_SECONDS,
        DEFAULT_STEP_SECONDS,
    )

    cal = sub.add_parser(
        "calibrate",
        help="damper calibration (thesis 5.3): plan a run, fit the map from logs, plot, compare",
        description="MR damper calibration on the vehicle (thesis section 5.3): write the run "
        "plan the daemon executes, fit the damper map Fd(v, i) from the recorded runs, draw "
        "Fig 5.5-5.7, compare two maps. See docs/calibration.md.",
    )
    cal_sub = cal.add_subparsers(dest="calibrate_command", metavar="ACTION", required=True)

    p = cal_sub.add_parser(
        "plan",
        help="write the run plan (constant-current schedule + driver instructions)",
        description="Write the calibration run plan: a quiet start, then one constant-current "
        "step per current while the driver does harsh pitching manoeuvres. Its `schedule:` is "
        "a ready `controller.schedule` for `controller.kind: current_schedule`; with --config "
        "the output is instead a complete daemon config running the plan.",
    )
    p.add_argument(
        "--currents",
        default=DEFAULT_CURRENTS,
        help=f"START:STOP:STEP in A (STOP included) or a list 0,1.26,3.36 "
        f"(default {DEFAULT_CURRENTS}: 11 steps like the thesis)",
    )
    p.add_argument(
        "--seconds",
        type=positive_float,
        default=DEFAULT_STEP_SECONDS,
        help=f"duration of each current step [s] (default {DEFAULT_STEP_SECONDS:g})",
    )
    p.add_argument(
        "--quiet-seconds",
        type=non_negative_float,
        default=DEFAULT_QUIET_SECONDS,
        help="standing-still start for the static wheel loads [s] "
        f"(default {DEFAULT_QUIET_SECONDS:g}; 0 = none)",
    )
    p.add_argument(
        "--config",
        metavar="BASE.yaml",
        help="write a complete daemon config: BASE with controller.kind current_schedule and "
        "this schedule (the currents are checked against its amplifier.max_current)",
    )
    p.add_argument("-o", "--output", required=True, help="plan (or config) YAML to write")
    p.add_argument("--json", action="store_true", help="print a JSON summary on stdout")
    p.set_defaults(handler=_cmd_plan)

    f = cal_sub.add_parser(
        "fit",
        help="fit the damper map from recorded runs and write the calibration file",
        description="Fit the MR damper map from calibration runs and write the calibration "
        "file the daemon loads (vehicle.damper_map).",
        epilog=EPILOG_FIT,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    f.add_argument("logs", nargs="+", metavar="LOG", help=".mcap, .log, .asc, .blf files")
    f.add_argument(
        "--config",
        required=True,
        help="vehicle config (masses, stiffnesses, corner positions, DBC, estimator filters)",
    )
    f.add_argument("-o", "--output", required=True, help="calibration file to write (YAML)")
    f.add_argument("--dbc", help="DBC to decode with (default: the config's `dbc:`)")
    f.add_argument(
        "--force", action="store_true", help="write even if the checks fail (reasons recorded)"
    )
    f.add_argument("--json", action="store_true", help="JSON summary on stdout, no progress bar")
    f.add_argument(
        "--corners", default="fl,fr,rl,rr", help="corners to pool into the map (default all)"
    )
    f.add_argument(
        "--static-load",
        choices=("auto", "quiet", "config"),
        default="auto",
        help="static wheel load and travel: from the log's quiet start (quiet), from "
        "(ms+mu)g and zero travel (config), or quiet when the log has one (auto, default)",
    )
    f.add_argument(
        "--allow-truncated",
        action="store_true",
        help="read a truncated MCAP (killed writer) up to its last complete chunk",
    )
    g = f.add_argument_group("fit checks")
    g.add_argument("--min-extrema", type=count, default=12, help="per current (default 12)")
    g.add_argument(
        "--min-extrema-per-side", type=count, default=4, help="per current and sign (default 4)"
    )
    g.add_argument(
        "--min-coverage",
        type=positive_float,
        default=0.1,
        help="largest |velocity| each current must reach on both sides [m/s] (default 0.1)",
    )
    g.add_argument(
        "--monotone-tolerance",
        type=non_negative_float,
        default=0.03,
        help="allowed drop of |Fd| to the next higher current, fraction of the force scale "
        "(default 0.03)",
    )
    g = f.add_argument_group("fit tuning")
    g.add_argument(
        "--current-tolerance",
        type=positive_float,
        default=0.1,
        help="band of one constant-current step and level clustering [A] (default 0.1)",
    )
    g.add_argument(
        "--min-velocity",
        type=positive_float,
        default=0.02,
        help="smallest |v| and prominence of a velocity extremum [m/s] (default 0.02)",
    )
    g.add_argument(
        "--smooth-hz",
        type=positive_float,
        default=8.0,
        help="zero-phase low-pass before picking extrema [Hz] (default 8: below wheel hop)",
    )
    g.add_argument("--bins", type=count, default=8, help="velocity bins per side (default 8)")
    g.add_argument(
        "--velocity-points", type=count, default=81, help="velocity grid points (default 81)"
    )
    g.add_argument(
        "--velocity-max",
        type=positive_float,
        help="half-width of the velocity grid [m/s] (default: the covered range)",
    )
    f.set_defaults(handler=_cmd_fit)

    pl = cal_sub.add_parser(
        "plot",
        help="draw Fig 5.5 (Fd(v) per current), 5.6 (3-D map), 5.7 (inverse) as PNG",
        description="Draw a calibration file as thesis Fig 5.5 (force vs velocity per "
        "current; dashed outside the range the fit covered), Fig 5.6 (3-D surface) and Fig 5.7 "
        "(inverse map: current for velocity and force demand).",
    )
    pl.add_argument("map", help="calibration file (or builtin:default)")
    pl.add_argument("--out", required=True, help="output directory (created if missing)")
    pl.add_argument("--json", action="store_true", help="print the written files as JSON")
    pl.set_defaults(handler=_cmd_plot)

    d = cal_sub.add_parser(
        "diff",
        help="compare two maps: force differences per current (RMS, max), optional plot",
        description="Compare damper maps A and B on their common velocity and current range: "
        "per current the RMS and largest force difference B - A.",
    )
    d.add_argument("a", metavar="A", help="calibration file (or builtin:default)")
    d.add_argument("b", metavar="B", help="calibration file (or builtin:default)")
    d.add_argument("--out", help="directory for diff.png")
    d.add_argument("--json", action="store_true", help="print the comparison as JSON")
    d.set_defaults(handler=_cmd_diff)


def _print_json(data: Any) -> None:
    print(json.dumps(data, indent=2, sort_keys=False))


# -- plan -------------------------------------------------------------------------------------


def _cmd_plan(args: argparse.Namespace) -> int:
    from semiactive.atomic import write_text_atomic
    from semiactive.calibration.plan import (
        config_yaml,
        parse_currents,
        plan_as_config,
        plan_document,
        plan_yaml,
    )
    from semiactive.config import load_config, load_yaml, parse_config

    max_current = 4.2
    base: Any = None
    if args.config:
        base_cfg = load_config(args.config)
        max_current = base_cfg.amplifier.max_current
        base = load_yaml(args.config)
    currents = parse_currents(args.currents, max_current)
    doc = plan_document(currents, args.seconds, args.quiet_seconds)
    if base is not None:
        config = plan_as_config(base, doc, base_cfg)
        parse_config(config, source=f"{args.output} (from {args.config})")  # must load as is
        text = config_yaml(config, doc)
    else:
        text = plan_yaml(doc)
    write_text_atomic(args.output, text)
    if args.json:
        _print_json(
            {
                "output": args.output,
                "kind": "config" if base is not None else "plan",
                **{
                    k: doc[k]
                    for k in (
                        "currents",
                        "step_seconds",
                        "quiet_seconds",
                        "total_seconds",
                        "schedule",
                    )
                },
            }
        )
    else:
        what = "daemon config" if base is not None else "plan"
        print(
            f"wrote {what} {args.output}: {len(currents)} currents "
            f"({', '.join(f'{c:g}' for c in currents)} A) x {args.seconds:g} s after a "
            f"{args.quiet_seconds:g} s quiet start, {doc['total_seconds']:.0f} s in all"
        )
        if base is None:
            print(
                "use: put its `schedule:` under `controller:` with `kind: current_schedule` "
                "(or run `semiactive calibrate plan --config vehicle.yaml` for a whole config)"
            )
    return 0


# -- fit --------------------------------------------------------------------------------------


def _progress_factory(enabled: bool) -> Any:
    def wrap(items: Iterable[T], total: int | None, label: str) -> Iterator[T]:
        from tqdm import tqdm

        yield from tqdm(
            items,
            total=total,
            desc=f"reading {label}",
            unit=" frames",
            unit_scale=True,
            file=sys.stderr,
            leave=False,
            disable=not enabled,
        )

    return wrap


def _cmd_fit(args: argparse.Namespace) -> int:
    from semiactive.atomic import atomic_path
    from semiactive.calibration.calibrate import FitOptions, calibrate
    from semiactive.calibration.fit import FitSettings
    from semiactive.config import load_config
    from semiactive.damper_file import save_damper_map
    from semiactive.firmware_interface.codec import database_for, load_database

    cfg = load_config(args.config)
    db = load_database(args.dbc) if args.dbc else database_for(cfg)
    corners = tuple(c.strip().lower() for c in args.corners.split(",") if c.strip())
    options = FitOptions(
        settings=FitSettings(
            min_extrema=args.min_extrema,
            min_extrema_per_side=args.min_extrema_per_side,
            min_coverage=args.min_coverage,
            bins_per_side=args.bins,
            monotone_tolerance=args.monotone_tolerance,
            velocity_points=args.velocity_points,
            velocity_max=args.velocity_max,
        ),
        corners=corners,
        current_tolerance=args.current_tolerance,
        min_velocity=args.min_velocity,
        smooth_hz=args.smooth_hz,
        static=args.static_load,
        allow_truncated=args.allow_truncated,
    )
    show = not args.json and sys.stderr.isatty()
    output = Path(args.output)
    if output.is_dir():
        raise UserError(f"{output}: is a directory, expected the calibration file name")
    if not (output.parent if str(output.parent) else Path(".")).is_dir():
        raise UserError(f"{output}: directory {output.parent} does not exist")
    for log in args.logs:
        _check_log_file(Path(log))
    try:
        result = calibrate(args.logs, cfg, db, options, progress=_progress_factory(show))
    except OSError as exc:  # a log that vanished or cannot be read mid-way: one line
        where = exc.filename or ", ".join(args.logs)
        raise UserError(f"{where}: cannot read: {exc.strerror or exc}") from None
    refused = bool(result.problems) and not args.force
    summary = _fit_summary(result, output, written=not refused)
    if refused:
        if args.json:
            _print_json(summary)
        raise FitRefused(
            f"fit refused, nothing written to {output}:\n  - "
            + "\n  - ".join(result.problems)
            + "\n(--force writes the map anyway and records these as warnings)"
        )
    # save_damper_map checks the map by loading it back; atomic_path gives the file the mode of
    # the one it replaces (0644 when new), so the service user can still read it after a refit
    with atomic_path(output) as tmp:
        save_damper_map(
            result.dmap,
            tmp,
            provenance=result.provenance,
            fit_quality=result.fit_quality,
            warnings=result.warnings,
        )
    if args.json:
        _print_json(summary)
    else:
        print(_fit_text(result, output))
    return 0


def _check_log_file(p: Path) -> None:
    """A log must be a regular file: a FIFO or a device would block the reader or never end."""
    import stat

    try:
        mode = p.stat().st_mode
    except OSError:
        return  # missing/unreadable: the reader says so (RecordingError) with its wording
    if not stat.S_ISREG(mode) and not stat.S_ISDIR(mode):
        raise UserError(f"{p}: not a regular file, expected a recording (.mcap or CAN log)")


def _fit_summary(result: Any, output: Path, *, written: bool) -> dict[str, Any]:
    fq = result.fit_quality
    return {
        "ok": not result.problems,
        "written": written,
        "output": str(output),
        "currents": [c.current for c in result.curves],
        "velocity_range": fq["velocity_range"],
        "residual_rms": fq["residual_rms"],
        "residual_rms_relative": fq["residual_rms_relative"],
        "velocity_range_per_current": fq["velocity_range_per_current"],
        "extrema_per_current": fq["extrema_per_current"],
        "problems": result.problems,
        "notes": result.notes,
        "inputs": [
            {
                "file": str(log.path),
                "sha256": log.sha256,
                "time_range": list(log.time_range),
                "samples": log.samples,
                "frames": log.decode,
                "static_reference": log.static.source,
            }
            for log in result.logs
        ],
    }


def _fit_text(result: Any, output: Path) -> str:
    fq = result.fit_quality
    lines = []
    for log in result.logs:
        d = log.decode
        rejected = sum(d["rejected"].values())
        lines.append(
            f"{log.path}: {d['frames']} frames, {sum(d['decoded'].values())} decoded, "
            f"{rejected} rejected (CRC/counter), {sum(d['unknown_ids'].values())} with IDs "
            f"not in the DBC; {log.time_range[1] - log.time_range[0]:.1f} s; static load from "
            f"{log.static.source.replace('_', ' ')}"
        )
    lines.append(
        f"{'current [A]':>11}  {'extrema -/+':>11}  {'covered [m/s]':>17}  {'residual RMS':>12}"
    )
    for c in result.curves:
        key = f"{c.current:g}"
        lo, hi = fq["velocity_range_per_current"][key]
        lines.append(
            f"{c.current:11.3f}  {c.count_negative:5d}/{c.count_positive:<5d}  "
            f"{lo:+8.3f}..{hi:+7.3f}  {fq['residual_rms'][key]:7.1f} N "
            f"({100 * fq['residual_rms_relative'][key]:.1f} %)"
        )
    for w in result.warnings:
        lines.append(f"warning: {w}")
    lines.append(f"wrote {output}")
    return "\n".join(lines)


# -- plot / diff --------------------------------------------------------------------------------


def _cmd_plot(args: argparse.Namespace) -> int:
    from semiactive.calibration.plots import plot_all
    from semiactive.damper_file import load_damper_map

    dmap = load_damper_map(args.map)
    files = plot_all(dmap, Path(args.out))
    if args.json:
        _print_json({"map": args.map, "files": [str(f) for f in files]})
    else:
        for f in files:
            print(f"wrote {f}")
    return 0


def _cmd_diff(args: argparse.Namespace) -> int:
    from semiactive.calibration.compare import diff_maps, diff_table
    from semiactive.calibration.plots import plot_diff
    from semiactive.damper_file import load_damper_map

    a = load_damper_map(args.a)
    b = load_damper_map(args.b)
    d = diff_maps(a, b)
    plot = plot_diff(d, args.a, args.b, Path(args.out)) if args.out else None
    if args.json:
        _print_json(
            {
                "a": args.a,
                "b": args.b,
                "velocity_range": [float(d.velocity[0]), float(d.velocity[-1])],
                "rms": d.rms,
                "max_abs": d.max_abs,
                "per_current": [
                    {
                        "current": r.current,
                        "rms": r.rms,
                        "relative_rms": None
                        if r.relative_rms != r.relative_rms
                        else r.relative_rms,
                        "max_abs": r.max_abs,
                        "at_velocity": r.at_velocity,
                    }
                    for r in d.rows
                ],
                "plot": str(plot) if plot else None,
            }
        )
    else:
        print(diff_table(d, args.a, args.b))
        if plot:
            print(f"wrote {plot}")
    return 0
