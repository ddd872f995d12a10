"""``semiactive dbc``: inspect the CAN matrix (busload, dump, check)."""

from __future__ import annotations

import argparse
import json
from typing import Any

from semiactive.cli_args import positive_float
from semiactive.errors import UserError

_DBC_HELP = "DBC file, or builtin:semiactive (the shipped matrix, default)"


def register(sub: Any) -> None:
    """Add ``dbc busload|dump|check`` to the top-level parser."""
    p = sub.add_parser(
        "dbc",
        help="the CAN matrix: worst-case bus load, signal table, consistency check",
        description="Inspect the CAN matrix the daemon and the HIL node use.",
    )
    acts = p.add_subparsers(dest="dbc_command", metavar="ACTION", required=True)

    b = acts.add_parser(
        "busload",
        help="worst-case bus load from the cycle times, with bit stuffing",
        description="Worst-case bus load of every cyclic frame (classic CAN: stuffed frame "
        "length incl. interframe space; --fd: the same payloads as CAN FD frames with bit-rate "
        "switch). 'total' includes HIL-only frames (SYNC, the lockstep worst case); 'vehicle' "
        "leaves them out.",
    )
    b.add_argument("--dbc", default="builtin:semiactive", help=_DBC_HELP)
    b.add_argument(
        "--bitrate", type=int, default=1_000_000, help="(nominal) bitrate [bit/s], default 1000000"
    )
    b.add_argument("--fd", action="store_true", help="model CAN FD frames with bit-rate switch")
    b.add_argument(
        "--data-bitrate",
        type=int,
        default=5_000_000,
        help="CAN FD data-phase bitrate [bit/s], default 5000000 (only with --fd)",
    )
    b.add_argument(
        "--limit",
        type=positive_float,
        default=None,
        metavar="PCT",
        help="exit with status 1 when the total load exceeds PCT percent",
    )
    b.add_argument("--json", action="store_true", help="print JSON instead of a table")
    b.set_defaults(handler=_cmd_busload)

    d = acts.add_parser(
        "dump",
        help="messages and signals with scaling, range, unit and cycle time",
        description="One line per signal: bits, scale/offset, range, unit; per message: ID, DLC, "
        "cycle time, sender, E2E data id.",
    )
    d.add_argument("--dbc", default="builtin:semiactive", help=_DBC_HELP)
    d.add_argument("--json", action="store_true", help="print JSON instead of a table")
    d.set_defaults(handler=_cmd_dump)

    c = acts.add_parser(
        "check",
        help="check that a DBC fits the codec (messages, signals, ranges, layout)",
        description="Load a DBC the way the daemon does and report the first problem, or OK.",
    )
    c.add_argument("--dbc", default="builtin:semiactive", help=_DBC_HELP)
    c.set_defaults(handler=_cmd_check)

    dec = acts.add_parser(
        "decode",
        help="decode candump text (a file or stdin): signals and the counter/CRC verdict",
        description="Decode candump output (log format '(ts) vcan0 123#DATA', or the screen "
        "format '  vcan0  123   [8]  11 22 ..') like `cantools decode`, each message followed "
        "by the receive path's verdict: ok, or why it would be rejected (crc, counter_repeat, "
        "counter_jump, dlc, out_of_range, unknown_id, ...). Lines that are no frame (candump "
        "-d's DROPCOUNT lines) are skipped and counted. Live: candump vcan0 | semiactive dbc "
        "decode",
    )
    dec.add_argument(
        "file", nargs="?", default="-", help="candump text file (default: - = standard input)"
    )
    dec.add_argument("--dbc", default="builtin:semiactive", help=_DBC_HELP)
    dec.add_argument("--single-line", action="store_true", help="one line per frame")
    dec.add_argument("--json", action="store_true", help="one JSON object per frame")
    dec.set_defaults(handler=_cmd_decode)


def _cmd_busload(args: argparse.Namespace) -> int:
    from semiactive.firmware_interface.busload import database_bus_load
    from semiactive.firmware_interface.codec import load_database

    if args.bitrate <= 0:
        raise UserError(f"--bitrate must be > 0 (got {args.bitrate})")
    if args.fd and args.data_bitrate < args.bitrate:
        raise UserError(
            f"--data-bitrate ({args.data_bitrate}) must be >= --bitrate ({args.bitrate})"
        )
    db = load_database(args.dbc)
    load = database_bus_load(
        db.dbc, args.bitrate, fd=args.fd, data_bitrate=args.data_bitrate if args.fd else None
    )
    if args.json:
        out = load.to_json()
        out["dbc"] = str(db.path)
        out["limit_pct"] = args.limit
        print(json.dumps(out, indent=2))
    else:
        kind = (
            f"CAN FD {args.bitrate}/{args.data_bitrate} bit/s"
            if args.fd
            else (f"classic CAN {args.bitrate} bit/s")
        )
        print(f"{db.path}: worst-case bus load, {kind}")
        print(
            f"{'message':<18} {'id':>5} {'bytes':>5} {'cycle':>8} {'bits':>6} {'bit/s':>9} "
            f"{'load':>7}  sender"
        )
        for m in load.messages:
            cycle = f"{m.cycle_ms:g} ms" if m.cycle_ms else "event"
            print(
                f"{m.name:<18} {m.frame_id:#5x} {m.payload_bytes:>5} {cycle:>8} "
                f"{m.frame_bits:>6.1f} {m.bits_per_s:>9.0f} {m.load_pct:>6.2f}%  "
                f"{','.join(m.senders)}"
            )
        print(f"{'total (HIL lockstep, incl. SYNC)':<46} {load.total_pct:>17.2f}%")
        print(f"{'vehicle (without HIL-only frames)':<46} {load.vehicle_pct:>17.2f}%")
    if args.limit is not None and load.total_pct > args.limit:
        if not args.json:
            print(f"over the limit of {args.limit:g} %")
        return 1
    return 0


def _signal_rows(db: Any) -> list[dict[str, Any]]:
    rows = []
    for spec in db.specs:
        m = db.dbc.get_message_by_name(spec.name)
        for s in m.signals:
            rows.append(
                {
                    "message": m.name,
                    "signal": s.name,
                    "start": s.start,
                    "length": s.length,
                    "signed": s.is_signed,
                    "scale": s.scale,
                    "offset": s.offset,
                    "minimum": s.minimum,
                    "maximum": s.maximum,
                    "unit": s.unit or "",
                    "comment": s.comment or "",
                }
            )
    return rows


def _cmd_dump(args: argparse.Namespace) -> int:
    from semiactive.firmware_interface.codec import load_database

    db = load_database(args.dbc)
    messages: list[dict[str, Any]] = []
    for spec in sorted(db.specs, key=lambda s: s.frame_id):
        c = spec.compiled
        messages.append(
            {
                "name": c.name,
                "id": c.frame_id,
                "dlc": c.dlc,
                "cycle_ms": c.cycle_time * 1000.0 if c.cycle_time else None,
                "senders": list(c.senders),
                "e2e_data_id": c.e2e.data_id if c.e2e else None,
                "sample_type": spec.binding.sample_type.__name__,
            }
        )
    signals = _signal_rows(db)
    secured = [  # the SecOC CAN FD variants (docs/security.md)
        {
            "name": x.name,
            "id": x.frame_id,
            "length": x.length,
            "authenticates": x.authentic_name,
            "secoc_data_id": x.data_id,
            "freshness_bits": x.freshness_bits,
            "mac_bits": x.mac_bits,
        }
        for x in sorted(db.secured.values(), key=lambda x: x.frame_id)
    ]
    if args.json:
        doc = {"dbc": str(db.path), "messages": messages, "signals": signals, "secured": secured}
        print(json.dumps(doc, indent=2))
        return 0
    print(f"{db.path}")
    for msg in messages:
        cycle = f"{msg['cycle_ms']:g} ms" if msg["cycle_ms"] else "event"
        e2e = f", E2E data id {msg['e2e_data_id']:#06x}" if msg["e2e_data_id"] else ""
        print(
            f"\n{msg['name']} id {msg['id']:#05x}, {msg['dlc']} bytes, every {cycle}, "
            f"from {','.join(msg['senders'])}{e2e} -> {msg['sample_type']}"
        )
        for s in (r for r in signals if r["message"] == msg["name"]):
            sign = "s" if s["signed"] else "u"
            print(
                f"  {s['signal']:<22} bits {s['start']:>2}+{s['length']:<2}{sign} "
                f"x{s['scale']:<8g} {s['offset']:+g}  [{s['minimum']:g} .. {s['maximum']:g}] "
                f"{s['unit']}"
            )
    for x in secured:
        print(
            f"\n{x['name']} id {x['id']:#05x}, CAN FD {x['length']} bytes: {x['authenticates']} "
            f"+ {x['freshness_bits']}-bit freshness + {x['mac_bits']}-bit AES-CMAC, SecOC data "
            f"id {x['secoc_data_id']:#06x}"
        )
    return 0


def _cmd_check(args: argparse.Namespace) -> int:
    from semiactive.firmware_interface.codec import load_database

    db = load_database(args.dbc)
    n_sig = sum(len(s.compiled.signals) for s in db.specs)
    protected = sum(1 for s in db.specs if s.compiled.e2e is not None)
    secured = ", ".join(sorted(db.secured)) or "none"
    print(
        f"{db.path}: OK ({len(db.specs)} messages, {n_sig} data signals, {protected} E2E "
        f"protected, SecOC variants of {secured})"
    )
    return 0


def _cmd_decode(args: argparse.Namespace) -> int:
    import sys
    from pathlib import Path

    from semiactive.firmware_interface.codec import load_database
    from semiactive.firmware_interface.decode import run_decode

    db = load_database(args.dbc)
    if args.file == "-":
        verdicts, reader = run_decode(
            sys.stdin, db, sys.stdout, as_json=args.json, single_line=args.single_line
        )
    else:
        from semiactive.fileio import stat_regular

        path = Path(args.file)
        stat_regular(path, "a candump text file", UserError)
        try:
            with open(path, encoding="utf-8", errors="replace") as f:
                verdicts, reader = run_decode(
                    f, db, sys.stdout, as_json=args.json, single_line=args.single_line
                )
        except OSError as exc:
            raise UserError(f"{path}: cannot read: {exc.strerror or exc}") from None
    if reader.frames == 0 and reader.skipped_lines:
        line, text = reader.first_skipped[0]
        raise UserError(f"{args.file}: no candump frame in it (line {line}: {text!r})")
    counts = ", ".join(f"{n} {v}" for v, n in sorted(verdicts.items()))
    skipped = reader.describe_skipped()
    print(
        f"dbc decode: {reader.frames} frames ({counts or 'none'})"
        + (f"; {skipped}" if skipped else ""),
        file=sys.stderr,
    )
    return 0
