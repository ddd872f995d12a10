"""The calibration run plan (thesis section 5.3): which currents, how long, what the driver does.

The thesis characterised the MR damper on the car itself: for each current from 0 to 4.2 A the
driver made harsh pitching manoeuvres in a straight line (periodic accelerating and braking) to
get large suspension speeds, and the damping force came from the unsprung-mass equation
(Eq 5.2). A plan is that list of constant-current steps, written so the daemon's
``current_schedule`` controller executes it as it stands: its ``schedule:`` list is exactly
``controller.schedule`` of a config (``{current, duration}`` entries), and
:func:`plan_as_config` writes a complete daemon config around it.

The first step is a quiet start: the car stands still (engine running, nobody moving in it) so
the fit can take the static wheel loads and the static travel from the log (docs/calibration.md).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import yaml

from semiactive.config import Config
from semiactive.errors import UserError

PLAN_FORMAT = "semiactive-calibration-plan"
PLAN_VERSION = 1
DEFAULT_CURRENTS = "0:4.2:0.42"
DEFAULT_STEP_SECONDS = 20.0
DEFAULT_QUIET_SECONDS = 5.0

INSTRUCTIONS = """\
Damper calibration run (thesis section 5.3). Straight, level, dry road with room to brake.
1. Start the daemon with this schedule (controller.kind: current_schedule) and logging on.
2. Quiet start: stand still for the first {quiet:g} s (engine running, nobody moving in the car);
   the fit takes the static wheel loads and travels from this part of the log.
3. Then, for {n} steps of {step:g} s at {currents}, drive harsh pitching
   manoeuvres in a straight line: accelerate hard, brake hard, repeat about every 1-2 s,
   varying how hard you accelerate and brake (soft to harsh) so the suspension sees both
   small and large speeds. Keep pitching through every step; the current changes by itself.
4. Stop the daemon after {total:.0f} s (the schedule would start over); calibrate with:
   semiactive calibrate fit RUN.mcap --config vehicle.yaml -o damper.yaml
"""


class PlanError(UserError):
    """A plan option (currents, durations) is invalid."""


@dataclass(frozen=True)
class PlanStep:
    current: float
    """Coil current [A]."""
    duration: float
    """How long it is held [s]."""


MAX_CURRENTS = 200
"""Most constant-current steps of one plan: at the default step length that is over an hour
of driving, and finer than the amplifier's current resolution matters for the map."""


MAX_STEP_SECONDS = 3600.0
"""Longest step of a plan [s]."""


def parse_currents(spec: str, max_current: float = 4.2) -> list[float]:
    """Currents [A] from ``START:STOP:STEP`` (STOP included) or a comma list ``0,1.26,3.36``."""
    text = spec.strip()
    try:
        if ":" in text:
            parts = [float(p) for p in text.split(":")]
            if len(parts) != 3:
                raise PlanError(f"--currents {spec!r}: expected START:STOP:STEP, e.g. 0:4.2:0.42")
            start, stop, step = parts
            if not step > 0 or stop < start:
                raise PlanError(
                    f"--currents {spec!r}: STEP must be > 0 and STOP >= START (got {spec})"
                )
            if not all(math.isfinite(v) for v in parts):
                raise PlanError(f"--currents {spec!r}: START, STOP and STEP must be finite")
            n = math.floor((stop - start) / step + 1e-9)
            if n + 1 > MAX_CURRENTS:
                raise PlanError(
                    f"--currents {spec!r}: {n + 1} currents, more than {MAX_CURRENTS} "
                    "(is the step right?)"
                )
            values = [round(start + k * step, 6) for k in range(n + 1)]
        else:
            values = [float(p) for p in text.split(",") if p.strip()]
    except ValueError:
        raise PlanError(
            f"--currents {spec!r}: not numbers; use START:STOP:STEP (0:4.2:0.42) or a list "
            "(0,1.26,3.36)"
        ) from None
    if len(values) < 2:
        raise PlanError(f"--currents {spec!r}: a map needs at least two currents")
    if len(values) > MAX_CURRENTS:
        raise PlanError(f"--currents {spec!r}: more than {MAX_CURRENTS} currents")
    bad = [v for v in values if not (math.isfinite(v) and 0.0 <= v <= max_current + 1e-9)]
    if bad:
        raise PlanError(
            f"--currents {spec!r}: {bad[0]:g} A is outside 0..{max_current:g} A "
            "(the amplifier limit)"
        )
    if len(set(values)) != len(values):
        raise PlanError(f"--currents {spec!r}: a current is listed twice")
    return values


def build_plan(
    currents: Sequence[float], step_seconds: float, quiet_seconds: float = DEFAULT_QUIET_SECONDS
) -> list[PlanStep]:
    """The schedule: a quiet start at the first current, then one step per current."""
    if not (math.isfinite(step_seconds) and step_seconds > 0):
        raise PlanError(f"--seconds must be > 0 (got {step_seconds:g})")
    if not (math.isfinite(quiet_seconds) and quiet_seconds >= 0):
        raise PlanError(f"--quiet-seconds must be >= 0 (got {quiet_seconds:g})")
    for flag, seconds in (("--seconds", step_seconds), ("--quiet-seconds", quiet_seconds)):
        if seconds > MAX_STEP_SECONDS:
            raise PlanError(
                f"{flag} {seconds:g}: a step longer than {MAX_STEP_SECONDS:g} s is not a "
                "calibration step (the driver repeats the manoeuvre for its whole length)"
            )
    steps = [PlanStep(float(currents[0]), float(quiet_seconds))] if quiet_seconds > 0 else []
    steps += [PlanStep(float(c), float(step_seconds)) for c in currents]
    return steps


def schedule_list(steps: Sequence[PlanStep]) -> list[dict[str, float]]:
    """``controller.schedule`` entries: ``[{current, duration}, ...]``."""
    return [{"current": s.current, "duration": s.duration} for s in steps]


def plan_document(
    currents: Sequence[float], step_seconds: float, quiet_seconds: float = DEFAULT_QUIET_SECONDS
) -> dict[str, Any]:
    """The plan file's content (see module doc)."""
    steps = build_plan(currents, step_seconds, quiet_seconds)
    total = sum(s.duration for s in steps)
    shown = ", ".join(f"{c:g}" for c in currents) + " A"
    return {
        "format": PLAN_FORMAT,
        "version": PLAN_VERSION,
        "currents": [float(c) for c in currents],
        "step_seconds": float(step_seconds),
        "quiet_seconds": float(quiet_seconds),
        "total_seconds": float(total),
        "instructions": INSTRUCTIONS.format(
            quiet=quiet_seconds, total=total, n=len(currents), step=step_seconds, currents=shown
        ),
        "schedule": schedule_list(steps),
    }


class _Dumper(yaml.SafeDumper):
    """Safe YAML with multi-line strings as literal blocks (the instructions stay readable)."""


def _str(dumper: yaml.SafeDumper, value: str) -> yaml.ScalarNode:
    style = "|" if "\n" in value else None
    return dumper.represent_scalar("tag:yaml.org,2002:str", value, style=style)


_Dumper.add_representer(str, _str)


def _dump(data: Any) -> str:
    return yaml.dump(data, Dumper=_Dumper, sort_keys=False, width=100)


def plan_yaml(doc: dict[str, Any]) -> str:
    header = (
        "# semiactive calibration run plan (thesis section 5.3).\n"
        "# `schedule:` is a ready controller.schedule: put it under `controller:` with\n"
        "# `kind: current_schedule` (or make a whole config: semiactive calibrate plan --config).\n"
    )
    return header + _dump(doc)


def plan_as_config(base: dict[str, Any], doc: dict[str, Any], base_cfg: Config) -> dict[str, Any]:
    """A complete daemon config: ``base`` (parsed YAML) with its controller running the plan.

    Relative file paths of ``base`` (damper map, DBC) are made absolute against ``base_dir`` so
    the new file works from wherever it is written.
    """
    out = dict(base)
    controller = dict(out.get("controller") or {})
    controller["kind"] = "current_schedule"
    controller["schedule"] = doc["schedule"]
    out["controller"] = controller
    vehicle = dict(out.get("vehicle") or {})
    if "damper_map" in vehicle:
        vehicle["damper_map"] = base_cfg.resolve_ref(base_cfg.vehicle.damper_map, absolute=True)
    out["vehicle"] = vehicle
    if "dbc" in out:
        out["dbc"] = base_cfg.resolve_ref(base_cfg.dbc, absolute=True)
    return out


def config_yaml(config: dict[str, Any], doc: dict[str, Any]) -> str:
    comment = "".join(f"# {line}\n" if line else "#\n" for line in doc["instructions"].splitlines())
    return (
        "# semiactive daemon config for a damper calibration run (semiactive calibrate plan).\n"
        + comment
        + _dump(config)
    )
