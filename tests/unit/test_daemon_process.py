"""``semiactive run`` as a real process: signals, sd_notify, the MCAP file it leaves, bad input.

The virtual bus is in-process only, so these daemons have no peer: they sit in WAIT_SENSORS,
still cycle, send failsafe commands and log, which is what the signal tests need.
"""

from __future__ import annotations

import os
import re
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
import yaml

from semiactive.firmware_interface.codec import FrameReceiver, load_database
from semiactive.firmware_interface.frames import ControllerMode, DamperCommand
from semiactive.recording import RecordingError, read_events, read_frames

TIMEOUT = 30


def write_config(tmp_path: Path, sts: Path, **overrides: Any) -> Path:
    data = yaml.safe_load(sts.read_text())
    data["bus"] = {"interface": "virtual", "channel": f"proc-{os.getpid()}-{time.time_ns()}"}
    data["logging"] = {"directory": str(tmp_path / "logs")}
    data["realtime"] = {"sched_fifo_priority": 0, "gc_freeze": True, "lock_memory": False}
    for key, value in overrides.items():
        data[key] = {**data.get(key, {}), **value} if isinstance(value, dict) else value
    path = tmp_path / "vehicle.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


class Notify:
    """A $NOTIFY_SOCKET for the child: what systemd would receive."""

    def __init__(self, tmp_path: Path) -> None:
        self.path = str(tmp_path / "notify.sock")
        self.sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
        self.sock.bind(self.path)
        self.messages: list[str] = []

    def wait_for(self, text: str, timeout: float = TIMEOUT) -> None:
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            self.sock.settimeout(max(0.01, end - time.monotonic()))
            try:
                self.messages.append(self.sock.recv(4096).decode())
            except TimeoutError:
                break
            if any(text in m for m in self.messages):
                return
        raise AssertionError(f"no {text!r} from the daemon; got {self.messages}")


@pytest.fixture
def notify(tmp_path: Path) -> Iterator[Notify]:
    n = Notify(tmp_path)
    yield n
    n.sock.close()


def start(config: Path, notify: Notify, *args: str, watchdog_usec: int = 0) -> subprocess.Popen:
    env = {**os.environ, "NOTIFY_SOCKET": notify.path}
    if watchdog_usec:
        env["WATCHDOG_USEC"] = str(watchdog_usec)
    return subprocess.Popen(
        [sys.executable, "-m", "semiactive.cli", "run", "--config", str(config), *args],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def semiactive(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "semiactive.cli", *args],
        capture_output=True,
        text=True,
        timeout=TIMEOUT,
    )


def finish(proc: subprocess.Popen, sig: int) -> tuple[int, str]:
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=TIMEOUT)
    return proc.returncode, err


def the_log(tmp_path: Path) -> Path:
    [path] = sorted((tmp_path / "logs").glob("*.mcap"))
    return path


def test_sigterm_sends_failsafe_closes_the_log_and_exits_0(
    tmp_path: Path, sts_config_path: Path, notify: Notify
) -> None:
    proc = start(write_config(tmp_path, sts_config_path), notify, watchdog_usec=100_000)
    notify.wait_for("READY=1")
    notify.wait_for("WATCHDOG=1")  # cycles run, so the watchdog is fed
    time.sleep(0.3)
    code, err = finish(proc, signal.SIGTERM)
    assert code == 0, err
    assert "Traceback" not in err
    assert "SIGTERM received" in err
    m = re.search(r"frames sent=(\d+) received=(\d+)", err)
    assert m, err
    sent, received = int(m[1]), int(m[2])
    assert sent > 50 and received == 0
    # The file is complete (no allow_truncated) and holds every frame sent and received.
    frames = list(read_frames(the_log(tmp_path)))
    assert sum(f.direction == "tx" for f in frames) == sent
    assert sum(f.direction == "rx" for f in frames) == received
    # Its last command is the failsafe one, with a valid counter and CRC.
    rx = FrameReceiver(load_database(), accept={DamperCommand})
    cmds = [rx.receive(_as_msg(f), 0.0) for f in frames if f.arbitration_id == 32]
    assert rx.stats.rejected == 0
    last = cmds[-1]
    assert isinstance(last, DamperCommand) and last.mode == ControllerMode.FAILSAFE
    kinds = [e["kind"] for e in read_events(the_log(tmp_path))]
    assert kinds.count("stop") == 2 and "realtime" in kinds
    assert any(m.startswith("STATUS=WAIT_SENSORS") for m in notify.messages)


def _as_msg(f: Any) -> Any:
    import can

    return can.Message(arbitration_id=f.arbitration_id, data=f.data, is_extended_id=False)


def test_sigint_stops_cleanly_too(tmp_path: Path, sts_config_path: Path, notify: Notify) -> None:
    proc = start(write_config(tmp_path, sts_config_path), notify)
    notify.wait_for("READY=1")
    code, err = finish(proc, signal.SIGINT)
    assert code == 0, err
    assert len(list(read_frames(the_log(tmp_path)))) > 0


def test_sighup_with_a_broken_calibration_keeps_the_old_map(
    tmp_path: Path, sts_config_path: Path, notify: Notify
) -> None:
    from semiactive.damper_file import load_damper_map, save_damper_map

    cal = tmp_path / "damper.yaml"
    save_damper_map(load_damper_map("builtin:default"), cal, provenance={}, fit_quality={})
    config = write_config(tmp_path, sts_config_path, vehicle={"damper_map": str(cal)})
    proc = start(config, notify)
    notify.wait_for("READY=1")
    cal.write_text("format: semiactive-damper-map\nversion: 1\nvelocity_grid: [oops\n")
    proc.send_signal(signal.SIGHUP)
    time.sleep(1.0)  # the reload runs on the loop; give it a moment before stopping
    assert proc.poll() is None, "SIGHUP must not stop the daemon"
    code, err = finish(proc, signal.SIGTERM)
    assert code == 0, err
    assert "calibration reload refused" in err and str(cal) in err
    assert f"keeping the map in use ({cal}, " in err
    [reload] = [e for e in read_events(the_log(tmp_path)) if e["kind"] == "reload"]
    assert reload["ok"] is False


def test_sigkill_leaves_a_log_readable_up_to_its_last_chunk(
    tmp_path: Path, sts_config_path: Path, notify: Notify
) -> None:
    proc = start(write_config(tmp_path, sts_config_path), notify)
    notify.wait_for("READY=1")
    path = the_log(tmp_path)
    end = time.monotonic() + TIMEOUT
    # header, metadata (with the config, map and DBC a replay needs: ~50 kB) and schemas
    start_size = path.stat().st_size
    while path.stat().st_size < start_size + 40_000 and time.monotonic() < end:  # chunks
        time.sleep(0.1)
    proc.kill()
    proc.communicate(timeout=TIMEOUT)
    assert proc.returncode == -signal.SIGKILL
    with pytest.raises(RecordingError, match="truncated"):
        list(read_frames(path))
    frames = list(read_frames(path, allow_truncated=True))
    assert len(frames) > 100
    assert all(f.direction == "tx" for f in frames)


def test_a_bad_config_exits_2_with_the_message(tmp_path: Path, sts_config_path: Path) -> None:
    config = write_config(tmp_path, sts_config_path, controller={"rate_hz": -5})
    r = semiactive("run", "--config", str(config))
    assert r.returncode == 2
    assert "controller.rate_hz" in r.stderr and "greater than 0" in r.stderr
    assert "Traceback" not in r.stderr
    assert not (tmp_path / "logs").exists()  # nothing was started or written

    r = semiactive("run", "--config", str(tmp_path / "missing.yaml"))
    assert r.returncode == 2 and "file not found" in r.stderr


def test_check_validates_config_calibration_and_dbc(tmp_path: Path, sts_config_path: Path) -> None:
    ok = semiactive("run", "--check", "--config", str(write_config(tmp_path, sts_config_path)))
    assert ok.returncode == 0, ok.stderr
    assert "OK" in ok.stdout and "builtin:default" in ok.stdout

    broken = tmp_path / "broken.yaml"
    broken.write_text("format: something-else\n")
    config = write_config(tmp_path, sts_config_path, vehicle={"damper_map": str(broken)})
    r = semiactive("run", "--check", "--config", str(config))
    assert r.returncode == 2 and str(broken) in r.stderr and "format" in r.stderr

    dbc = tmp_path / "bad.dbc"
    dbc.write_text("this is not a DBC\n")
    config = write_config(tmp_path, sts_config_path, dbc=str(dbc))
    r = semiactive("run", "--check", "--config", str(config))
    assert r.returncode == 2 and str(dbc) in r.stderr
    assert not (tmp_path / "logs").exists()


def test_bus_override_must_name_interface_and_channel(
    tmp_path: Path, sts_config_path: Path
) -> None:
    config = write_config(tmp_path, sts_config_path)
    r = semiactive("run", "--check", "--config", str(config), "--bus", "can0")
    assert r.returncode == 2 and "INTERFACE:CHANNEL" in r.stderr
    r = semiactive("run", "--check", "--config", str(config), "--bus", "socketcan:vcan0")
    assert r.returncode == 0 and "bus socketcan:vcan0" in r.stdout


def test_duration_runs_then_stops_cleanly(tmp_path: Path, sts_config_path: Path) -> None:
    config = write_config(tmp_path, sts_config_path)
    r = semiactive(
        "run", "--config", str(config), "--duration", "0.5", "--log-dir", str(tmp_path / "other")
    )
    assert r.returncode == 0, r.stderr
    [path] = (tmp_path / "other").glob("*.mcap")
    assert len(list(read_frames(path))) > 0
    assert not (tmp_path / "logs").exists()
