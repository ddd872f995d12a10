"""Files on the vehicle (issue 14 items 9, 11): what the daemon's file handling costs and whether
SIGTERM completes after a SIGHUP reload from a FIFO.

Prints

  stop after FIFO reload  ``semiactive run`` (virtual bus, no peer) with its damper map replaced
                          by a FIFO nobody writes; SIGHUP, then SIGTERM: seconds from SIGTERM
                          to exit, or "hung" after --stop-timeout (issue 14 item 11: the
                          reload's executor thread blocked in open() and asyncio.run() joined it);
  retention scan          :func:`semiactive.daemon.logwriter.apply_retention` over N log files
                          with nothing to delete [ms] (it runs at start and on every rotation);
  retention delete        the same deleting half of them by the byte budget [ms].

Nothing is asserted: the figures compare builds on one machine (docs/daemon.md, "Files on the
vehicle"). Run it from the checkout whose code is measured:

    .venv/bin/python bench/files_on_vehicle.py [--files 1000] [--json]
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import yaml

from semiactive.config import builtin_config_path
from semiactive.damper_file import load_damper_map, save_damper_map


def stop_after_fifo_reload(tmp: Path, stop_timeout_s: float) -> float | None:
    """Seconds from SIGTERM to exit after a SIGHUP reload from a FIFO; None if it hung."""
    damper = tmp / "damper.yaml"
    save_damper_map(load_damper_map("builtin:default"), damper, provenance={}, fit_quality={})
    data = yaml.safe_load(builtin_config_path().read_text())
    data["bus"] = {"interface": "virtual", "channel": f"bench-files-{os.getpid()}"}
    data["logging"] = {"directory": str(tmp / "logs")}
    data["realtime"] = {"sched_fifo_priority": 0, "gc_freeze": True, "lock_memory": False}
    data["vehicle"]["damper_map"] = str(damper)
    config = tmp / "vehicle.yaml"
    config.write_text(yaml.safe_dump(data))
    notify_path = tmp / "notify.sock"
    notify = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    notify.bind(str(notify_path))
    notify.settimeout(60)
    proc = subprocess.Popen(
        [sys.executable, "-m", "semiactive.cli", "run", "--config", str(config)],
        env={**os.environ, "NOTIFY_SOCKET": str(notify_path)},
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        while "READY=1" not in notify.recv(4096).decode():
            pass
        damper.unlink()
        os.mkfifo(damper)
        proc.send_signal(signal.SIGHUP)
        time.sleep(1.0)  # the reload starts (and, before the fix, blocks in open())
        t0 = time.monotonic()
        proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(stop_timeout_s)
        except subprocess.TimeoutExpired:
            return None
        return time.monotonic() - t0
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        notify.close()


def retention_ms(tmp: Path, n_files: int) -> tuple[float, float] | None:
    """(scan with nothing to delete, delete half by the byte budget) [ms] over n_files; None
    for a build without log retention."""
    try:
        from semiactive.daemon.logwriter import apply_retention
    except ImportError:
        return None

    now = time.time()
    size = 1000
    for k in range(n_files):
        p = tmp / f"semiactive-20261201T{k // 60 % 24:02d}{k % 60:02d}00Z-{k:04d}.mcap"
        p.write_bytes(b"\0" * size)
        os.utime(p, (now - k * 60.0, now - k * 60.0))
    t = time.perf_counter()
    apply_retention(tmp, max_bytes=10 * n_files * size, max_age_s=None, now_s=now)
    scan = time.perf_counter() - t
    t = time.perf_counter()
    apply_retention(tmp, max_bytes=n_files * size // 2, max_age_s=None, now_s=now)
    delete = time.perf_counter() - t
    return scan * 1e3, delete * 1e3


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--files", type=int, default=1000, help="log files for the retention figures")
    ap.add_argument("--stop-timeout", type=float, default=20.0, help="s to wait for the exit")
    ap.add_argument("--json", action="store_true", help="print JSON")
    args = ap.parse_args(argv)
    result: dict[str, Any] = {}
    with tempfile.TemporaryDirectory(prefix="bench-files-") as d:
        stop = stop_after_fifo_reload(Path(d), args.stop_timeout)
        result["stop_after_fifo_reload_s"] = stop
    with tempfile.TemporaryDirectory(prefix="bench-files-") as d:
        ret = retention_ms(Path(d), args.files)
    scan, delete = ret if ret is not None else (None, None)
    result.update(files=args.files, retention_scan_ms=scan, retention_delete_half_ms=delete)
    result["load_1min"] = os.getloadavg()[0]
    if args.json:
        print(json.dumps(result, indent=2))
        return 0
    stop_text = "hung" if stop is None else f"{stop:.2f} s"
    print(f"{'stop after FIFO reload':28s} {stop_text}")
    if scan is None or delete is None:
        print(f"{'retention':28s} (this build has none)")
    else:
        print(f"{'retention scan':28s} {scan:.1f} ms  ({args.files} files, nothing to delete)")
        print(f"{'retention delete':28s} {delete:.1f} ms  ({args.files // 2} of them deleted)")
    print(f"{'load average (1 min)':28s} {result['load_1min']:.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
