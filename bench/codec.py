"""Cost of the CAN codec per control cycle: the generated fast path against cantools.

Prints the median cost [us] of
  cycle      decode IMU + TRAVEL through FrameReceiver (CRC, counter, range, validity) and
             encode DAMPER_COMMAND through FrameEncoder into a can.Message (target <= 20 us);
  lockstep   the same plus decoding the SYNC frame;
  full set   encode and decode one frame of every message of the matrix;
and the same work done with cantools' own encode/decode (CRC-8 added in Python) for
comparison. SecOC (docs/security.md): the cycle with the IMU verified and DAMPER_COMMAND
authenticated (16-bit freshness, 64-bit AES-128-CMAC on the CAN FD variants), per frame the
IMU receive and the command encode with and without it, the bare sign/verify of the profile,
and each cycle as a share of the 1 kHz cycle budget (1000 us).

Each figure is the median over --repeats runs of --cycles cycles of wall-clock time; the
fastest run ("best"), the median CPU time of this thread ("cpu", what the work
itself costs when other processes share the cores) and the 1-minute load average are
printed too, because on a shared machine other processes inflate the wall-clock median.

    .venv/bin/python bench/codec.py [--json] [--cycles N] [--repeats N]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time
from collections.abc import Callable
from typing import Any

import can

from semiactive.config import SafetyConfig
from semiactive.firmware_interface.codec import (
    FrameEncoder,
    FrameReceiver,
    load_database,
    secure_link,
)
from semiactive.firmware_interface.crc import e2e_crc
from semiactive.firmware_interface.frames import (
    AmplifierFault,
    AmplifierStatus,
    ControllerMode,
    ControllerStatus,
    DamperCommand,
    ImuSample,
    SpeedSample,
    SyncFrame,
    TravelSample,
    WheelLoadSample,
)
from semiactive.firmware_interface.secoc import Authenticator, SecOCKey, Verifier

TARGET_US = 20.0
CYCLE_BUDGET_US = 1000.0  # one cycle at 1 kHz
SECURED = ("IMU", "DAMPER_COMMAND")
BENCH_KEY = SecOCKey(bytes(range(1, 17)), "bench (a fixed test key)")
CYCLE_SAMPLES = 16  # one full turn of the 4-bit rolling counter

FULL_SET: list[Any] = [
    SyncFrame(7),
    DamperCommand((0.41, 0.52, 0.33, 0.64), True, ControllerMode.ACTIVE, 7),
    ImuSample(0.8, 0.05, -0.03),
    TravelSample((0.012, -0.004, 0.021, -0.017)),
    AmplifierStatus((1.7, 2.2, 1.4, 2.7), AmplifierFault.NONE),
    WheelLoadSample((5400.0, 5500.0, 5300.0, 5450.0)),
    SpeedSample(22.2),
    ControllerStatus(ControllerMode.ACTIVE, (0.2, 0.3, 0.4, 0.5), 0, 17),
]


def _runs_us(
    fn: Callable[[int], None], cycles: int, repeats: int
) -> tuple[list[float], list[float]]:
    """Per-cycle cost [us] of each run: (wall clock, CPU time of this thread)."""
    fn(cycles)  # warm up
    wall, cpu = [], []
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.thread_time()
        fn(cycles)
        c1, t1 = time.thread_time(), time.perf_counter()
        wall.append((t1 - t0) / cycles * 1e6)
        cpu.append((c1 - c0) / cycles * 1e6)
    return wall, cpu


def measure(cycles: int, repeats: int) -> dict[str, Any]:
    db = load_database()
    sensors = FrameEncoder(db)  # the IMU/TRAVEL/HIL side
    imu = [sensors.encode(ImuSample(0.8 + 0.01 * k, 0.05, -0.03)) for k in range(CYCLE_SAMPLES)]
    trv = [sensors.encode(TravelSample((0.01, -0.004, 0.02, -0.017))) for _ in range(CYCLE_SAMPLES)]
    sync = [sensors.encode(SyncFrame(k)) for k in range(CYCLE_SAMPLES)]
    command = FULL_SET[1]
    dt = 0.001

    def fast_cycle(n: int, with_sync: bool = False) -> None:
        rx = FrameReceiver(db, SafetyConfig())
        tx = FrameEncoder(db)
        for i in range(n):
            k = i % CYCLE_SAMPLES
            now = i * dt
            if with_sync:
                rx.receive(sync[k], now)
            rx.receive(imu[k], now)
            rx.receive(trv[k], now)
            tx.encode(command, now)
        assert not rx.rejections, rx.rejections

    def fast_full(n: int) -> None:
        rx = FrameReceiver(db, SafetyConfig(counter_max_step=15))
        tx = FrameEncoder(db)
        for i in range(n):
            now = i * dt
            for sample in FULL_SET:
                rx.receive(tx.encode(sample, now), now)
        assert not rx.rejections, rx.rejections

    # cantools doing the same work: decode + CRC/counter/range check, encode + CRC
    msgs = {s.name: db.dbc.get_message_by_name(s.name) for s in db.specs}
    e2e = {s.name: s.compiled.e2e for s in db.specs}

    def ct_decode(name: str, m: can.Message) -> dict[str, Any]:
        d = bytes(m.data)
        info = e2e[name]
        if info is not None and e2e_crc(info.data_id, d[1:]) != d[0]:
            raise AssertionError("crc")
        return msgs[name].decode(d, decode_choices=False, scaling=True)  # type: ignore[no-any-return]

    def ct_encode(name: str, signals: dict[str, Any], counter: int) -> can.Message:
        info = e2e[name]
        m = msgs[name]
        if info is not None:
            signals[info.counter_signal] = counter
            signals[info.crc_signal] = 0
            body = m.encode(signals, strict=True)
            signals[info.crc_signal] = e2e_crc(info.data_id, body[1:])
        data = m.encode(signals, strict=True)
        return can.Message(arbitration_id=m.frame_id, data=data, is_extended_id=False)

    cmd_spec = db.spec_for(DamperCommand)
    cmd_signals = dict(
        zip(cmd_spec.compiled.signals, cmd_spec.binding.to_values(command), strict=True)
    )
    cmd_signals = {k: int(v) if isinstance(v, bool) else v for k, v in cmd_signals.items()}
    cmd_signals["CMD_Mode"] = int(cmd_signals["CMD_Mode"])

    def ct_cycle(n: int) -> None:
        for i in range(n):
            k = i % CYCLE_SAMPLES
            ct_decode("IMU", imu[k])
            ct_decode("TRAVEL", trv[k])
            ct_encode("DAMPER_COMMAND", dict(cmd_signals), k)

    full_signals = []
    for sample in FULL_SET:
        spec = db.spec_for(type(sample))
        values = spec.binding.to_values(sample)
        sig = {
            n: int(v) if isinstance(v, bool | int) else v
            for n, v in zip(spec.compiled.signals, values, strict=True)
        }
        full_signals.append((spec.name, sig))

    def ct_full(n: int) -> None:
        for i in range(n):
            for name, sig in full_signals:
                ct_decode(name, ct_encode(name, dict(sig), i % 16))

    # SecOC: secured IMU frames with freshness 1..cycles, received in order by a fresh
    # receiver each run (a replayed frame would be rejected, not measured)
    signer = FrameEncoder(db)
    secure_link(db, SECURED, BENCH_KEY, encoder=signer)
    imu_sec = [
        signer.encode(ImuSample(0.8 + 0.01 * (k % CYCLE_SAMPLES), 0.05, -0.03))
        for k in range(cycles)
    ]

    def secured_pair() -> tuple[FrameEncoder, FrameReceiver]:
        rx = FrameReceiver(db, SafetyConfig())
        tx = FrameEncoder(db)
        secure_link(db, SECURED, BENCH_KEY, encoder=tx, receiver=rx)
        return tx, rx

    def secoc_cycle(n: int) -> None:
        tx, rx = secured_pair()
        for i in range(n):
            now = i * dt
            rx.receive(imu_sec[i], now)
            rx.receive(trv[i % CYCLE_SAMPLES], now)
            tx.encode(command, now)
        assert not rx.rejections, rx.rejections

    def imu_receive(n: int) -> None:
        rx = FrameReceiver(db, SafetyConfig())
        for i in range(n):
            rx.receive(imu[i % CYCLE_SAMPLES], i * dt)
        assert not rx.rejections, rx.rejections

    def imu_receive_secured(n: int) -> None:
        _, rx = secured_pair()
        for i in range(n):
            rx.receive(imu_sec[i], i * dt)
        assert not rx.rejections, rx.rejections

    def command_encode(n: int) -> None:
        tx = FrameEncoder(db)
        for _ in range(n):
            tx.encode(command)

    def command_encode_secured(n: int) -> None:
        tx, _ = secured_pair()
        for _ in range(n):
            tx.encode(command)

    cmd_layout = db.secured["DAMPER_COMMAND"]
    payload = bytes(cmd_layout.authentic_length)
    signed = [b""] * cycles

    def sign(n: int) -> None:
        auth = Authenticator(cmd_layout, BENCH_KEY)
        for i in range(n):
            signed[i] = auth.secure(payload)

    sign(cycles)

    def verify(n: int) -> None:
        ver = Verifier(cmd_layout, BENCH_KEY)
        for i in range(n):
            ver.verify(signed[i])
        assert ver.freshness == n

    load_before = os.getloadavg()[0]
    runs = {
        "cycle_us": _runs_us(fast_cycle, cycles, repeats),
        "lockstep_cycle_us": _runs_us(lambda n: fast_cycle(n, True), cycles, repeats),
        "full_set_us": _runs_us(fast_full, cycles, repeats),
        "cantools_cycle_us": _runs_us(ct_cycle, max(cycles // 4, 1), repeats),
        "cantools_full_set_us": _runs_us(ct_full, max(cycles // 4, 1), repeats),
        "secoc_cycle_us": _runs_us(secoc_cycle, cycles, repeats),
        "imu_receive_us": _runs_us(imu_receive, cycles, repeats),
        "imu_receive_secoc_us": _runs_us(imu_receive_secured, cycles, repeats),
        "command_encode_us": _runs_us(command_encode, cycles, repeats),
        "command_encode_secoc_us": _runs_us(command_encode_secured, cycles, repeats),
        "secoc_sign_us": _runs_us(sign, cycles, repeats),
        "secoc_verify_us": _runs_us(verify, cycles, repeats),
    }
    results = {k: statistics.median(v[0]) for k, v in runs.items()}
    best = {k: min(v[0]) for k, v in runs.items()}
    cpu = {k: statistics.median(v[1]) for k, v in runs.items()}
    return {
        "target_us": TARGET_US,
        "cycles": cycles,
        "repeats": repeats,
        "python": sys.version.split()[0],
        "cpus": os.cpu_count(),
        "loadavg_1min": [load_before, os.getloadavg()[0]],
        "results": results,
        "best": best,
        "cpu": cpu,
        "cycle_within_target": results["cycle_us"] <= TARGET_US,
        "cycle_cpu_within_target": cpu["cycle_us"] <= TARGET_US,
        "secoc": {
            "secured": list(SECURED),
            "cycle_budget_us": CYCLE_BUDGET_US,
            "cycle_cpu_us": cpu["cycle_us"],
            "secoc_cycle_cpu_us": cpu["secoc_cycle_us"],
            "overhead_cpu_us": cpu["secoc_cycle_us"] - cpu["cycle_us"],
            "cycle_budget_pct": 100.0 * cpu["cycle_us"] / CYCLE_BUDGET_US,
            "secoc_cycle_budget_pct": 100.0 * cpu["secoc_cycle_us"] / CYCLE_BUDGET_US,
        },
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--json", action="store_true", help="print the figures as JSON")
    p.add_argument("--cycles", type=int, default=2000, help="cycles per run (default 2000)")
    p.add_argument("--repeats", type=int, default=15, help="runs; the median is reported")
    args = p.parse_args(argv)
    if args.cycles <= 0 or args.repeats <= 0:
        p.error("--cycles and --repeats must be > 0")
    out = measure(args.cycles, args.repeats)
    if args.json:
        print(json.dumps(out, indent=2))
        return 0
    r, b, c = out["results"], out["best"], out["cpu"]
    la = out["loadavg_1min"]
    print(
        f"CAN codec cost per control cycle [us]: wall-clock median / best / CPU-time median of "
        f"{args.repeats} x {args.cycles} cycles; load average {la[0]:.2f} -> {la[1]:.2f} on "
        f"{out['cpus']} CPUs"
    )
    print(f"{'work':<50} {'fast path':>22} {'cantools':>22}")

    def cell(key: str) -> str:
        if key not in r:
            return "-"
        return f"{r[key]:.1f} / {b[key]:.1f} / {c[key]:.1f}"

    for key, label in (
        ("cycle", "cycle: decode IMU + TRAVEL, encode DAMPER_COMMAND"),
        ("lockstep_cycle", "lockstep cycle: + decode SYNC"),
        ("full_set", "full set: encode + decode every message once"),
    ):
        print(f"{label:<50} {cell(key + '_us'):>22} {cell('cantools_' + key + '_us'):>22}")
    print()
    print("SecOC (IMU verified, DAMPER_COMMAND authenticated) [us]: wall median / best / CPU")
    for key, label in (
        ("cycle", "cycle without SecOC"),
        ("secoc_cycle", "cycle with SecOC"),
        ("imu_receive", "IMU receive, classic frame"),
        ("imu_receive_secoc", "IMU receive, secured FD frame (verify)"),
        ("command_encode", "DAMPER_COMMAND encode, classic frame"),
        ("command_encode_secoc", "DAMPER_COMMAND encode, secured FD frame (sign)"),
        ("secoc_sign", "profile only: sign one 8-byte PDU"),
        ("secoc_verify", "profile only: verify one 8-byte PDU"),
    ):
        print(f"{label:<50} {cell(key + '_us'):>22}")
    sec = out["secoc"]
    print(
        f"share of the {CYCLE_BUDGET_US:g} us cycle budget (CPU time): "
        f"{sec['cycle_budget_pct']:.2f} % without, {sec['secoc_cycle_budget_pct']:.2f} % with "
        f"SecOC (+{sec['overhead_cpu_us']:.1f} us per cycle)"
    )
    wall = "within" if out["cycle_within_target"] else "OVER"
    cpu = "within" if out["cycle_cpu_within_target"] else "OVER"
    print(f"target {TARGET_US:g} us per cycle: wall-clock median {wall}, CPU time {cpu}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
