"""``semiactive sim node``: the simulated vehicle as a node on a CAN bus (see node.py)."""

from __future__ import annotations

import argparse
import json
import logging
import sys
from typing import Any

from semiactive.cli_args import positive_float
from semiactive.errors import UserError

_DESCRIPTION = """\
Put the simulated vehicle of a scenario on a CAN bus: it sends IMU, TRAVEL, WHEEL_LOAD,
VEHICLE_SPEED and AMPLIFIER_STATUS frames at their DBC cycle times from the simulated sensors,
drives its simulated amplifier from the DAMPER_COMMAND frames it receives (falling back to the
fallback duty when they stop for longer than amplifier.command_timeout), and acts out the
scenario's faults. It stops at the end of the scenario and prints what it did.

Clocks: real time (default; its own fixed-rate tick at controller.rate_hz) or --lockstep
(sends SYNC each period and waits for the daemon's command of that cycle: deterministic and as
fast as the CPUs allow; run the daemon with --trigger sync).
"""

_EPILOG = """\
examples (two terminals, SocketCAN vcan0):
  semiactive run --config config/sts.yaml --bus socketcan:vcan0 --trigger sync --log-dir logs
  semiactive sim node --scenario rough --bus socketcan:vcan0 --lockstep

  semiactive sim node --scenario scenarios/faults/dropout.yaml --bus socketcan:vcan0
Use `semiactive hil run` to start both and read the results back in one command.
"""


def add_node_command(sim_sub: Any) -> None:
    """Add ``sim node`` to the ``sim`` subparsers."""
    p = sim_sub.add_parser(
        "node",
        help="the simulated vehicle as a CAN node (sensor frames out, damper commands in)",
        description=_DESCRIPTION,
        epilog=_EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument(
        "--scenario",
        required=True,
        metavar="NAME|FILE",
        help="rough, bump, another name in scenarios/, or a scenario YAML file (faults: see "
        "scenarios/faults/)",
    )
    p.add_argument(
        "--config",
        default=None,
        metavar="FILE",
        help="vehicle/controller config (default: the shipped config/sts.yaml); the node uses "
        "its vehicle, amplifier, controller.rate_hz, safety and DBC",
    )
    p.add_argument(
        "--bus",
        metavar="INTERFACE:CHANNEL",
        help="CAN bus, e.g. socketcan:vcan0 (default: the config's bus)",
    )
    p.add_argument(
        "--lockstep",
        action="store_true",
        help="send SYNC each period and wait for the daemon's answer (daemon: --trigger sync)",
    )
    p.add_argument(
        "--duration",
        type=positive_float,
        metavar="SECONDS",
        help="stop after this much simulated time (default: the whole scenario)",
    )
    p.add_argument(
        "--substeps",
        type=int,
        default=1,
        metavar="N",
        help="plant integration sub-steps per period (default 1, as the offline simulation)",
    )
    p.add_argument(
        "--reply-timeout",
        type=positive_float,
        default=1.0,
        metavar="SECONDS",
        help="lockstep: wall-clock wait for the command of a cycle before going on without "
        "it (default 1)",
    )
    p.add_argument(
        "--startup-timeout",
        type=positive_float,
        default=60.0,
        metavar="SECONDS",
        help="lockstep: how long to wait for the daemon's first answer (default 60)",
    )
    p.add_argument(
        "--lost-poll",
        type=positive_float,
        default=0.005,
        metavar="SECONDS",
        help="lockstep: after 3 unanswered SYNCs in a row (daemon gone), wait only this long "
        "per period for it to come back (default 0.005)",
    )
    p.add_argument(
        "--progress",
        type=positive_float,
        default=1.0,
        metavar="SECONDS",
        help="print the simulated time to stderr every SECONDS of it (default 1)",
    )
    p.add_argument("--json", action="store_true", help="print the summary as one JSON line")
    p.add_argument("-v", "--verbose", action="store_true", help="debug logging")
    p.set_defaults(handler=_cmd_node)


def shortened(scenario: Any, duration: float | None) -> Any:
    """``scenario`` cut to ``duration`` [s] (validated again: the metrics window must fit)."""
    from semiactive.hil_sim.scenario import parse_scenario

    if duration is None or duration >= scenario.total_duration:
        return scenario
    data = scenario.model_dump(by_alias=True, exclude={"source"}, exclude_none=True)
    data["duration"] = duration
    metrics = data.get("metrics", {})
    if metrics.get("end") is not None and metrics["end"] > duration:
        metrics["end"] = duration
    return parse_scenario(data, source=f"{scenario.source} (first {duration:g} s)")


def _cmd_node(args: argparse.Namespace) -> int:
    from semiactive.config import builtin_config_path, load_config
    from semiactive.hil_sim.node import LockstepClock, RealtimeClock, VehicleNodeCore
    from semiactive.hil_sim.scenario import load_scenario

    logging.basicConfig(
        level=logging.DEBUG if args.verbose else logging.WARNING,
        format="%(levelname)s %(name)s: %(message)s",
        stream=sys.stderr,
    )
    cfg = load_config(args.config or builtin_config_path())
    scenario = shortened(load_scenario(args.scenario), args.duration)
    if args.substeps < 1:
        raise UserError(f"--substeps must be >= 1 (got {args.substeps})")
    key = None
    if cfg.security.authenticate:
        from semiactive.keystore import load_key

        key = load_key(cfg)
    core = VehicleNodeCore(cfg, scenario, substeps=args.substeps, secoc_key=key)
    bus = _open_bus(args.bus, cfg)

    def progress(c: VehicleNodeCore) -> None:
        print(
            f"sim node: t = {c.t:.3f} / {scenario.total_duration:g} s",
            file=sys.stderr,
            flush=True,
        )

    every = max(1, round(args.progress / core.dt))
    try:
        if args.lockstep:
            clock: Any = LockstepClock(
                core,
                bus,
                reply_timeout=args.reply_timeout,
                startup_timeout=args.startup_timeout,
                lost_poll=args.lost_poll,
                progress=progress,
                progress_every=every,
            )
        else:
            clock = RealtimeClock(core, bus, progress=progress, progress_every=every)
        if not args.json:
            print(
                f"sim node: {scenario.name} ({scenario.vehicle} car, {scenario.total_duration:g} s"
                f", {len(scenario.faults)} faults) on {bus.channel_info}, "
                + ("lockstep" if args.lockstep else f"real time at {core.rate_hz:g} Hz"),
                file=sys.stderr,
                flush=True,
            )
        try:
            stats = clock.run()
        except KeyboardInterrupt:
            stats = core.stats
            print("sim node: interrupted", file=sys.stderr)
    finally:
        bus.shutdown()
    if args.json:
        print(json.dumps({"scenario": scenario.name, **stats.as_dict()}))
    else:
        print(f"sim node: {stats.describe()}")
    return 0


def _open_bus(text: str | None, cfg: Any) -> Any:
    import can

    interface, channel = cfg.bus.interface, cfg.bus.channel
    if text:
        interface, sep, channel = text.partition(":")
        if not sep or not interface or not channel:
            raise UserError(f"--bus {text!r}: expected INTERFACE:CHANNEL, e.g. socketcan:vcan0")
    if interface == "virtual":
        raise UserError(
            "--bus virtual:...: python-can's virtual bus only reaches this process; use "
            "`semiactive hil run --bus virtual` to run the node and the daemon together, or a "
            "SocketCAN interface (socketcan:vcan0)"
        )
    try:
        # fd: SecOC-secured PDUs are CAN FD frames (config: bus.fd)
        return can.Bus(interface=interface, channel=channel, fd=cfg.bus.fd, **cfg.bus.options)
    except Exception as exc:
        # python-can's backends raise anything when their vendor library is missing (kvaser:
        # NameError from canlib), besides CanError/OSError/ValueError/ImportError/TypeError
        why = str(exc) if isinstance(exc, can.CanError | OSError | ValueError) else ""
        why = why or f"the {interface} driver is not usable here ({type(exc).__name__}: {exc})"
        raise UserError(f"cannot open CAN bus {interface}:{channel}: {why}") from None
