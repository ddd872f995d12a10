"""``semiactive run``: the controller daemon (see docs/daemon.md)."""

from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

from semiactive.cli_args import positive_float

if TYPE_CHECKING:
    from semiactive.config import Config

DEFAULT_CONFIG = "/etc/semiactive/vehicle.yaml"

_DESCRIPTION = """\
Run the semi-active suspension controller: receive IMU, travel and amplifier frames on the CAN
bus, run one control cycle per tick for all four corners (estimator -> controller -> inverse
damper map -> duty) and send one damper command frame per cycle. Every frame, every cycle's
state and every event go to an MCAP log in the configured directory.

Signals: SIGTERM/SIGINT send the failsafe command, close the log and exit 0; SIGHUP reloads
the calibration (a bad file is refused and the old map stays). Under systemd (Type=notify) it
reports READY=1, STATUS= and, while cycles run, WATCHDOG=1.
"""

_EPILOG = """\
examples:
  semiactive run --check --config /etc/semiactive/vehicle.yaml
  semiactive run --config config/sts.yaml --bus virtual:test --log-dir /tmp/logs --duration 5
  semiactive run --config config/sts.yaml --live            # Foxglove: ws://127.0.0.1:8765
"""


def register(sub: Any) -> None:
    """Add ``run`` to the top-level parser."""
    p = sub.add_parser(
        "run",
        help="run the controller daemon (or --check its config, calibration and DBC)",
        description=_DESCRIPTION,
        epilog=_EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument(
        "--config",
        default=DEFAULT_CONFIG,
        metavar="FILE",
        help=f"vehicle/controller YAML config (default {DEFAULT_CONFIG})",
    )
    p.add_argument(
        "--check",
        action="store_true",
        help="validate config, calibration and DBC, print what was loaded and exit "
        "(0 = good, 2 = a clear message says what is wrong)",
    )
    p.add_argument(
        "--duration",
        type=positive_float,
        metavar="SECONDS",
        help="stop cleanly after this many seconds (default: run until SIGTERM/SIGINT)",
    )
    p.add_argument(
        "--log-dir", metavar="DIR", help="MCAP log directory (overrides logging.directory)"
    )
    p.add_argument(
        "--no-log", action="store_true", help="do not write an MCAP log (logging.enabled: false)"
    )
    p.add_argument(
        "--bus",
        metavar="INTERFACE:CHANNEL",
        help="CAN bus override, e.g. socketcan:vcan0 or virtual:test (python-can interface)",
    )
    p.add_argument(
        "--trigger",
        choices=("timer", "imu", "sync"),
        help="cycle trigger override: timer (fixed rate), imu (each IMU frame), sync (each "
        "SYNC frame of the HIL node)",
    )
    p.add_argument(
        "--live",
        nargs="?",
        const="127.0.0.1:8765",
        default=None,
        metavar="HOST:PORT",
        help="serve the log's channels live over the Foxglove WebSocket protocol (default off; "
        "127.0.0.1:8765 when given without a value); open it in Foxglove: Open connection -> "
        "ws://HOST:PORT",
    )
    p.add_argument(
        "--live-rate",
        type=positive_float,
        default=100.0,
        metavar="HZ",
        help="--live: /control/cycle records sent per second (default 100; events, frames and "
        "status are all sent)",
    )
    p.add_argument("-v", "--verbose", action="store_true", help="debug logging")
    p.set_defaults(handler=_cmd_run)

    # `config check` is `run --check` (issue 25 item 11: 12 configs passed one and failed the
    # other); it lives here because the check is building the Daemon
    cfg = sub.add_parser("config", help="vehicle/controller configuration files")
    cfg_sub = cfg.add_subparsers(dest="config_command", metavar="ACTION", required=True)
    chk = cfg_sub.add_parser(
        "check",
        help="validate a config file and say what is wrong or that it is good",
        description="The checks of `semiactive run --check --config FILE` (docs/daemon.md, "
        '"What --check checks"): the file, its calibration, DBC and SecOC key, the bus '
        "settings and this host's real-time set-up; the bus is not opened.",
    )
    chk.add_argument("file", help="YAML config file, e.g. config/sts.yaml")
    chk.set_defaults(handler=_cmd_config_check)


def check_config(cfg: Config, name: str, log_dir: str | None = None) -> int:
    """``run --check`` and ``config check``: the very construction ``run`` does (calibration,
    DBC, controllers, frame codec, health, bus link, the host checks of the real-time set-up)
    and the log directory; only the bus is not opened and no log is started, so a config that
    passes here starts. Prints the OK line; every problem is a UserError."""
    from semiactive.daemon.daemon import Daemon, describe_secoc
    from semiactive.daemon.sdnotify import SdNotifier

    if cfg.logging.enabled:
        from semiactive.daemon.logwriter import check_log_directory

        where = Path(log_dir) if log_dir else Path(cfg.logging.directory)
        check_log_directory(where, "--log-dir" if log_dir else "logging.directory")
    loaded = Daemon(cfg, record=False, realtime=True, notifier=SdNotifier({})).loaded
    print(
        f"{name}: OK: vehicle {cfg.vehicle.name}, controller {cfg.controller.kind} "
        f"at {cfg.controller.rate_hz:g} Hz (trigger {cfg.controller.trigger}), "
        f"calibration {loaded.map_source}, DBC {loaded.dbc_source}, "
        f"bus {cfg.bus.interface}:{cfg.bus.channel}, SecOC {describe_secoc(loaded)}"
    )
    return 0


def _cmd_config_check(args: argparse.Namespace) -> int:
    from semiactive.config import load_config

    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    return check_config(load_config(args.file), args.file)


def _cmd_run(args: argparse.Namespace) -> int:
    from semiactive.config import load_config
    from semiactive.daemon.bus import parse_bus_override
    from semiactive.daemon.daemon import run_cli

    logging.basicConfig(
        level=logging.DEBUG if args.verbose else logging.INFO,
        format="%(levelname)s %(name)s: %(message)s",
        stream=sys.stderr,
    )
    if not args.verbose:
        logging.getLogger("can").setLevel(logging.WARNING)  # python-can is chatty at INFO
    cfg = load_config(args.config)
    updates: dict[str, Any] = {}
    if args.bus:
        updates["bus"] = parse_bus_override(args.bus, cfg.bus)
    if args.trigger:
        updates["controller"] = cfg.controller.model_copy(update={"trigger": args.trigger})
    if args.no_log:
        updates["logging"] = cfg.logging.model_copy(update={"enabled": False})
    if updates:
        cfg = cfg.model_copy(update=updates)
    if args.check:
        return check_config(cfg, args.config, args.log_dir)
    live = None
    if args.live is not None:
        from semiactive.daemon.live import LiveView, parse_address

        decoded = None
        if cfg.logging.decoded:  # the /can/decoded/* channels live too (from the config's DBC)
            from semiactive.daemon.decoded import decoded_signals
            from semiactive.firmware_interface.codec import database_for

            decoded = decoded_signals(database_for(cfg), cfg.logging.decoded)
        live = LiveView(
            parse_address(args.live),
            control_rate_hz=cfg.controller.rate_hz,
            cycle_rate_hz=args.live_rate,
            decoded=decoded,
        )
    return run_cli(cfg, duration=args.duration, log_dir=args.log_dir, live=live)
