"""``semiactive replay`` and ``semiactive log info|export|cat`` (docs/logs.md)."""

from __future__ import annotations

import argparse
import json
import logging
import sys
from pathlib import Path
from typing import Any

from semiactive.errors import UserError

_REPLAY_DESCRIPTION = """\
Feed the received frames of a daemon recording, in their recorded order and timing, through the
daemon's own read -> update -> write cycle code (no bus, no clock: lockstep on the log's own
timestamps) and compare the commands with the recorded ones. With the recording's own config,
damper map and DBC (kept in its metadata) a lockstep (trigger: sync) recording replays
bit-identically; with --config FILE it reports where and how much the commands change, the
damper force change at the recorded rattle velocities and the open-loop comfort/tire-force
estimates. Exit 0: identical, 1: different, 2: bad input.
"""

_REPLAY_EPILOG = """\
examples:
  semiactive replay tests/data/replay_lockstep.mcap
  semiactive replay drive.mcap --config tuned.yaml --out replay-out
  semiactive replay drive.mcap --config tuned.yaml --json
"""


def register(sub: Any) -> None:
    """Add ``replay`` and ``log`` to the top-level parser."""
    r = sub.add_parser(
        "replay",
        help="the controller against a recorded drive: same commands, or where they change",
        description=_REPLAY_DESCRIPTION,
        epilog=_REPLAY_EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    r.add_argument("log", metavar="LOG.mcap", help="a daemon recording")
    r.add_argument(
        "--config",
        metavar="FILE",
        help="replay with this config (default: the one recorded in the log)",
    )
    r.add_argument("--out", metavar="DIR", help="write replay.json, replay.txt, replay.png here")
    r.add_argument("--json", action="store_true", help="print the report as JSON")
    r.add_argument(
        "--allow-truncated",
        action="store_true",
        help="replay what a truncated recording (a killed daemon) holds instead of refusing it",
    )
    r.set_defaults(handler=_cmd_replay)

    from semiactive.logtools.commands import register_log

    register_log(sub)


def _cmd_replay(args: argparse.Namespace) -> int:
    from semiactive.logtools.replay import format_table, report, run_replay, write_outputs

    # the replayed daemon's mode changes are in the report, not on stderr
    logging.getLogger("semiactive.daemon").setLevel(logging.ERROR)
    out = Path(args.out) if args.out else None
    if out is not None and out.exists() and not out.is_dir():
        raise UserError(f"{out}: exists and is not a directory")
    result = run_replay(args.log, args.config, allow_truncated=args.allow_truncated)
    rep = report(result)
    if out is not None:
        written = write_outputs(result, rep, out)
        print(f"wrote {', '.join(str(p) for p in written)}", file=sys.stderr)
    if args.json:
        print(json.dumps(rep, indent=2))
    else:
        print(format_table(rep))
    return 0 if result.identical else 1
