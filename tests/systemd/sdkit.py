"""Helpers of the systemd tier: detection, systemctl/journalctl/can-utils wrappers, figures.

The tier runs where systemd is PID 1 and a vcan device can be created: natively on such a
machine, or in the vcan-vm guest booted with ``VCAN_VM_INIT=systemd`` (``make test-systemd``
does that on a kernel without SocketCAN). Detection opens nothing it would have to fake: it
reads /proc/1/comm and /run/systemd/system, and creates (then deletes) a vcan device.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TypeVar

ROOT = Path(__file__).resolve().parents[2]
UNIT = "semiactive.service"
UNIT_FILE = Path("/etc/systemd/system") / UNIT
NETWORK_FILE = Path("/etc/systemd/network/80-can0.network")
CONFIG = Path("/etc/semiactive/vehicle.yaml")
CALIBRATION = Path("/etc/semiactive/damper.yaml")
VENV = Path("/opt/semiactive")
BIN = Path("/usr/local/bin/semiactive")
LOG_DIR = Path("/var/log/semiactive")
SYSTEM_PYTHON = Path("/usr/bin/python3")
CAN = "can0"
IN_VCAN_VM = Path("/etc/vcan-vm").is_dir()
"""The vcan-vm guest (a throw-away overlay of the host root) rather than a real machine."""

T = TypeVar("T")


def run(
    cmd: list[str] | str, *, check: bool = True, timeout: float = 600, **kw: Any
) -> subprocess.CompletedProcess[str]:
    """Run a command (a list, or a string for ``sh -c``); ``check`` raises with its output."""
    shell = isinstance(cmd, str)
    r = subprocess.run(
        cmd, shell=shell, capture_output=True, text=True, timeout=timeout, check=False, **kw
    )
    if check and r.returncode != 0:
        raise AssertionError(f"{cmd!r} exited {r.returncode}:\n{r.stdout}\n{r.stderr}")
    return r


def why_not_here() -> str | None:
    """None where the tier can run; else the reason it cannot (the skip message)."""
    try:
        init = Path("/proc/1/comm").read_text().strip()
    except OSError as exc:
        return f"cannot read /proc/1/comm: {exc}"
    if init != "systemd" or not Path("/run/systemd/system").is_dir():
        return f"PID 1 is {init!r}, not systemd"
    if os.geteuid() != 0:
        return "needs root (it installs a unit, a venv in /opt and files in /etc)"
    for tool, pkg in (("candump", "can-utils"), ("cangen", "can-utils"), ("ip", "iproute2")):
        if shutil.which(tool) is None:
            return f"{tool} not found (apt-get install {pkg})"
    if not SYSTEM_PYTHON.exists():
        return f"{SYSTEM_PYTHON} not found (the service's venv must come from the system Python)"
    if not IN_VCAN_VM:
        # a real machine: never replace an installation or touch a real CAN interface
        for p in (UNIT_FILE, VENV, CONFIG):
            if p.exists():
                return f"{p} exists: this machine has an installation the tier would replace"
        if Path(f"/sys/class/net/{CAN}").exists():
            return f"{CAN} exists here: the tier needs to create (and delete) a vcan {CAN}"
    probe = "sa-vcanprobe"
    r = run(["ip", "link", "add", "dev", probe, "type", "vcan"], check=False)
    if r.returncode != 0:
        return f"cannot create a vcan device: {r.stderr.strip()}"
    run(["ip", "link", "del", probe], check=False)
    return None


def wait_for(what: str, probe: Callable[[], T | None], timeout: float, interval: float = 0.5) -> T:
    """Poll ``probe`` until it returns something truthy; AssertionError naming ``what``."""
    deadline = time.monotonic() + timeout
    while True:
        got = probe()
        if got:
            return got
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout:g} s waiting for {what}")
        time.sleep(interval)


def mono_us() -> int:
    """CLOCK_MONOTONIC [us], the clock of systemd's ``*TimestampMonotonic`` properties."""
    return time.monotonic_ns() // 1000


def show(*props: str, unit: str = UNIT) -> dict[str, str]:
    r = run(["systemctl", "show", unit, "--no-pager", *(f"-p{p}" for p in props)])
    out: dict[str, str] = {}
    for line in r.stdout.splitlines():
        k, _, v = line.partition("=")
        out[k] = v
    return out


def show_int(prop: str, unit: str = UNIT) -> int:
    v = show(prop, unit=unit)[prop]
    return int(v) if v and v.isdigit() else 0


def parse_usec(text: str) -> float:
    """systemd's time span text (``30s``, ``1min 30s``, ``100ms``, ``infinity``) [s]."""
    if text == "infinity":
        return float("inf")
    units = {"us": 1e-6, "ms": 1e-3, "s": 1.0, "min": 60.0, "h": 3600.0}
    total = 0.0
    for num, unit in re.findall(r"([\d.]+)\s*(us|ms|min|s|h)", text):
        total += float(num) * units[unit]
    return total


@dataclass
class Journal:
    """The unit's journal entries (daemon lines and PID 1's lines about it), read incrementally."""

    unit: str = UNIT
    entries: list[dict[str, Any]] = field(default_factory=list)
    _cursor: str | None = None

    def refresh(self) -> list[dict[str, Any]]:
        cmd = ["journalctl", "-u", self.unit, "-o", "json", "--no-pager"]
        cmd += [f"--after-cursor={self._cursor}"] if self._cursor else ["-b"]
        new = []
        for line in run(cmd, check=False).stdout.splitlines():
            try:
                e = json.loads(line)
            except ValueError:
                continue
            msg = e.get("MESSAGE")
            e["MESSAGE"] = msg if isinstance(msg, str) else ""
            new.append(e)
        if new:
            self._cursor = new[-1]["__CURSOR"]
            self.entries.extend(new)
        return new

    def find(self, pattern: str, after_us: int = 0) -> dict[str, Any] | None:
        """The first entry after ``after_us`` (monotonic) whose message matches ``pattern``."""
        rx = re.compile(pattern)
        for e in self.entries:
            if int(e["__MONOTONIC_TIMESTAMP"]) >= after_us and rx.search(e["MESSAGE"]):
                return e
        return None

    def wait(self, pattern: str, after_us: int, timeout: float) -> dict[str, Any]:
        def probe() -> dict[str, Any] | None:
            self.refresh()
            return self.find(pattern, after_us)

        return wait_for(f"journal line /{pattern}/", probe, timeout)

    def messages(self, after_us: int = 0) -> list[str]:
        return [e["MESSAGE"] for e in self.entries if int(e["__MONOTONIC_TIMESTAMP"]) >= after_us]


def t_us(entry: dict[str, Any]) -> int:
    return int(entry["__MONOTONIC_TIMESTAMP"])


@dataclass(frozen=True)
class Frame:
    t: float  # CLOCK_REALTIME [s], the kernel's receive timestamp
    can_id: int
    data: bytes


class Candump:
    """``candump -L`` on can0 into a file; frames parsed on demand."""

    def __init__(self, path: Path, ids: Iterable[int]) -> None:
        self.path = path
        filters = ",".join(f"{i:03X}:7FF" for i in ids)
        self._fh = path.open("ab")
        # SCHED_FIFO above the daemon (40): a monitor that a busy real-time loop cannot starve
        # into dropping frames (it sees the last failsafe command however loaded the CPU is)
        # -D: go on when can0 goes down; line-buffered into the file
        cmd = ["stdbuf", "-oL", "candump", "-D", "-L", f"{CAN},{filters}"]
        if shutil.which("chrt") is not None:
            cmd = ["chrt", "-f", "45", *cmd]
        self.proc = subprocess.Popen(cmd, stdout=self._fh, stderr=subprocess.STDOUT)

    def stop(self) -> None:
        if self.proc.poll() is None:
            self.proc.terminate()
            self.proc.wait(10)
        self._fh.close()

    def frames(self) -> list[Frame]:
        out = []
        for line in self.path.read_text(errors="replace").splitlines():
            m = re.match(r"\((\d+\.\d+)\) \S+ ([0-9A-Fa-f]+)#([0-9A-Fa-f]*)$", line.strip())
            if m:
                out.append(Frame(float(m[1]), int(m[2], 16), bytes.fromhex(m[3])))
        return out


@dataclass
class Figures:
    """What the tier measured; printed as a table at the end and written as JSON."""

    rows: list[tuple[str, str, str]] = field(default_factory=list)
    data: dict[str, Any] = field(default_factory=dict)

    def add(self, key: str, value: Any, text: str, note: str = "") -> None:
        self.data[key] = value
        self.rows.append((key, text, note))

    def table(self) -> str:
        if not self.rows:
            return ""
        w0 = max(len(r[0]) for r in self.rows)
        w1 = max(len(r[1]) for r in self.rows)
        lines = [f"{'figure':<{w0}}  {'value':>{w1}}  note", "-" * (w0 + w1 + 30)]
        lines += [f"{k:<{w0}}  {v:>{w1}}  {n}" for k, v, n in self.rows]
        return "\n".join(lines)


FIGURES = Figures()
