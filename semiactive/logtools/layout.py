"""A Foxglove layout for the logs and the live view: ``semiactive log layout -o FILE``.

The plots an engineer opens first on a drive: the commanded coil currents (with the amplifier's
measured ones where ``logging.decoded`` has AMPLIFIER_STATUS), the controller and corner modes,
the accelerations (IMU heave, estimated sprung and unsprung per corner), the dynamic tire-force
estimate (thesis Eq 4.4; with the measured wheel loads where WHEEL_LOAD is decoded), the
adaptation (alpha, Eq 4.10), and what went wrong (rejected frames, error frames, missed
deadlines, dropped log records) and the events. Built with foxglove-sdk's layout types
(``foxglove.layouts``); the file in the package (``semiactive/data/foxglove-layout.json``) is
this function's output (a test checks): in Foxglove, Layouts -> Import from file.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Literal

from semiactive.daemon.decoded import TOPIC_PREFIX

CORNERS = ("fl", "fr", "rl", "rr")
CORNER_SIGNAL = ("FL", "FR", "RL", "RR")
PACKAGED = "foxglove-layout.json"


def build_layout() -> str:
    """The layout as Foxglove's JSON (deterministic: the packaged file is this text)."""
    import foxglove.layouts as fl

    def series(path: str, label: str) -> Any:
        return fl.PlotSeries(value=path, label=label, timestamp_method="receiveTime")

    def per_corner(path: str, what: str) -> list[Any]:
        return [series(f"{path}[{i}]", f"{what} {c}") for i, c in enumerate(CORNERS)]

    def plot(title: str, paths: list[Any]) -> Any:
        return fl.PlotPanel(title=title, config=fl.PlotConfig(paths=paths, show_legend=True))

    amp = f"{TOPIC_PREFIX}AMPLIFIER_STATUS"
    wheel = f"{TOPIC_PREFIX}WHEEL_LOAD"
    currents = plot(
        "Coil current [A]: commanded, measured (AMPLIFIER_STATUS decoded)",
        per_corner("/control/cycle.current", "cmd")
        + [
            series(f"{amp}.AMP_Current{s}", f"meas {c}")
            for c, s in zip(CORNERS, CORNER_SIGNAL, strict=True)
        ],
    )
    modes = fl.StateTransitionsPanel(
        title="Modes",
        config=fl.StateTransitionsConfig(
            paths=[fl.StateTransitionsSeries(value="/control/cycle.mode", label="mode")]
            + [
                fl.StateTransitionsSeries(
                    value=f"/control/cycle.failsafe[{i}]", label=f"failsafe {c}"
                )
                for i, c in enumerate(CORNERS)
            ]
        ),
    )
    accel = plot(
        "Accelerations [m/s^2]: IMU heave, estimated sprung and unsprung",
        [
            series("/control/cycle.heave_accel", "IMU heave"),
            *per_corner("/control/cycle.outputs.sprung_accel", "sprung"),
            *per_corner("/control/cycle.outputs.unsprung_accel", "unsprung"),
        ],
    )
    tire = plot(
        "Dynamic tire force [N]: estimate (Eq 4.4), wheel load (WHEEL_LOAD decoded)",
        per_corner("/control/cycle.outputs.tire_force", "estimate")
        + [
            series(f"{wheel}.WL_Load{s}", f"load {c}")
            for c, s in zip(CORNERS, CORNER_SIGNAL, strict=True)
        ],
    )
    alpha = plot("Adaptation alpha (Eq 4.10)", per_corner("/control/cycle.outputs.alpha", "alpha"))
    problems = plot(
        "Rejections and faults (counts since start)",
        [
            series("/status.frames_rejected", "frames rejected"),
            series("/status.error_frames", "error frames"),
            series("/status.missed_deadlines", "missed deadlines"),
            series("/status.log_dropped", "log records dropped"),
            series("/status.send_failures", "send failures"),
        ],
    )
    events = fl.RawMessagesPanel(title="Events", config=fl.RawMessagesConfig(topic_path="/events"))

    def split(direction: Literal["row", "column"], *panels: Any) -> Any:
        return fl.SplitContainer(
            direction=direction, items=[fl.SplitItem(content=p, proportion=1) for p in panels]
        )

    layout = fl.Layout(
        content=fl.TabContainer(
            tabs=[
                fl.TabItem(
                    title="Dampers",
                    content=split(
                        "column", split("row", currents, tire), split("row", accel, alpha), modes
                    ),
                ),
                fl.TabItem(title="Faults", content=split("row", problems, events)),
            ],
            selected_tab_index=0,
        )
    )
    return json.dumps(json.loads(layout.to_json()), indent=2) + "\n"


def packaged_layout_path() -> Path:
    """The layout file shipped in the package."""
    return Path(__file__).resolve().parents[1] / "data" / PACKAGED
