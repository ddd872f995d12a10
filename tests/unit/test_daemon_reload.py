"""SIGHUP reloads read regular files only, with a time limit, and never hold up the stop
(issue 14 item 11: a reload blocked on a FIFO made SIGTERM hang).

The pytest timeouts below are guards only (on main these tests hang in ``open()`` of the FIFO
and the guard turns the hang into a failure); the assertions are on outcomes, never on times.
"""

from __future__ import annotations

import asyncio
import itertools
import os
import signal
import socket
import subprocess
import sys
import threading
from pathlib import Path

import pytest
import yaml

from semiactive.config import Config, load_config
from semiactive.control.damper_map import DamperMapError
from semiactive.daemon.daemon import Daemon
from semiactive.daemon.offloop import OffLoopBusy, OffLoopRunner, OffLoopTimeout
from semiactive.damper_file import load_damper_map, save_damper_map
from semiactive.fileio import read_regular_text
from semiactive.recording import read_events

GUARD_S = 60
_channels = itertools.count()


def write_map(path: Path) -> None:
    save_damper_map(load_damper_map("builtin:default"), path, provenance={}, fit_quality={})


def fifo_at(path: Path) -> None:
    """Replace ``path`` by a FIFO nobody writes to (open() of it blocks forever)."""
    path.unlink(missing_ok=True)
    os.mkfifo(path)


# ---- reading: regular files only, without blocking --------------------------------------


@pytest.mark.timeout(GUARD_S)
def test_a_fifo_damper_map_is_refused_without_blocking(tmp_path: Path) -> None:
    fifo = tmp_path / "damper.yaml"
    fifo_at(fifo)
    with pytest.raises(DamperMapError, match=r"damper.yaml: is a FIFO, expected a damper map"):
        load_damper_map(fifo)


@pytest.mark.timeout(GUARD_S)
def test_a_symlink_to_a_fifo_is_a_fifo(tmp_path: Path) -> None:
    fifo = tmp_path / "pipe"
    fifo_at(fifo)
    link = tmp_path / "damper.yaml"
    link.symlink_to(fifo)
    with pytest.raises(DamperMapError, match="is a FIFO"):
        load_damper_map(link)


def test_devices_directories_and_big_files_are_refused(tmp_path: Path) -> None:
    with pytest.raises(DamperMapError, match="is a character device"):
        load_damper_map("/dev/zero")  # a read of it would never end
    with pytest.raises(DamperMapError, match="is a directory"):
        load_damper_map(tmp_path)
    big = tmp_path / "big.yaml"
    big.write_bytes(b"#" * 2048)
    with pytest.raises(DamperMapError, match="2048 bytes, larger than the 1024 bytes limit for"):
        read_regular_text(big, max_bytes=1024, error=DamperMapError)
    assert read_regular_text(big, max_bytes=4096) == "#" * 2048


def test_a_regular_map_still_loads(tmp_path: Path) -> None:
    path = tmp_path / "damper.yaml"
    write_map(path)
    assert load_damper_map(path).source == str(path)


# ---- off the loop: a daemon thread, a time limit, one call at a time -------------------


def test_a_blocked_call_times_out_and_its_thread_cannot_hold_up_exit() -> None:
    release = threading.Event()
    runner = OffLoopRunner("test reload")

    async def main() -> None:
        with pytest.raises(OffLoopTimeout, match=r"test reload did not finish within 0\.05 s"):
            await runner.run(release.wait, 0.05)
        assert runner.busy  # still blocked: abandoned, not joined
        assert runner._thread is not None and runner._thread.daemon
        with pytest.raises(OffLoopBusy, match="previous test reload is still running"):
            await runner.run(lambda: 1, 1.0)
        release.set()
        assert runner._thread is not None
        runner._thread.join(GUARD_S)
        assert await runner.run(lambda: 42, GUARD_S) == 42

    asyncio.run(main())


def test_the_calls_exception_reaches_the_caller() -> None:
    def broken() -> None:
        raise DamperMapError("map.yaml: invalid")

    async def main() -> None:
        with pytest.raises(DamperMapError, match="invalid"):
            await OffLoopRunner("x").run(broken, GUARD_S)

    asyncio.run(main())


# ---- the daemon ----------------------------------------------------------------------------


def _cfg(sts_config_path: Path, tmp_path: Path, damper_map: Path) -> Config:
    base = load_config(sts_config_path)
    return base.model_copy(
        update={
            "bus": base.bus.model_copy(
                update={"interface": "virtual", "channel": f"reload-{next(_channels)}"}
            ),
            "vehicle": base.vehicle.model_copy(update={"damper_map": str(damper_map)}),
            "logging": base.logging.model_copy(update={"directory": str(tmp_path / "logs")}),
        }
    )


@pytest.mark.timeout(GUARD_S)
def test_a_reload_from_a_fifo_is_refused_and_the_daemon_stops(
    sts_config_path: Path, tmp_path: Path
) -> None:
    path = tmp_path / "damper.yaml"
    write_map(path)
    cfg = _cfg(sts_config_path, tmp_path, path)

    async def main() -> None:
        daemon = Daemon(cfg)
        before = daemon.controller.damper_map
        stop, ready = asyncio.Event(), asyncio.Event()
        task = asyncio.create_task(daemon.run(stop, ready=ready.set))
        await ready.wait()
        fifo_at(path)
        assert not await daemon.reload_calibration()
        assert daemon.controller.damper_map is before
        stop.set()
        summary = await task
        assert summary.reloads_refused == 1
        [event] = [e for e in read_events(summary.log_files[0]) if e["kind"] == "reload"]
        assert event["ok"] is False
        assert f"{path}: is a FIFO, expected a damper map YAML file" in event["message"]
        assert "keeping the map in use" in event["message"]

    asyncio.run(main())


@pytest.mark.timeout(GUARD_S)
def test_sighup_on_a_fifo_then_sigterm_stops_the_process(
    sts_config_path: Path, tmp_path: Path
) -> None:
    path = tmp_path / "damper.yaml"
    write_map(path)
    data = yaml.safe_load(sts_config_path.read_text())
    data["bus"] = {"interface": "virtual", "channel": f"reload-proc-{os.getpid()}"}
    data["logging"] = {"directory": str(tmp_path / "logs")}
    data["realtime"] = {"sched_fifo_priority": 0, "gc_freeze": True, "lock_memory": False}
    data["vehicle"]["damper_map"] = str(path)
    config = tmp_path / "vehicle.yaml"
    config.write_text(yaml.safe_dump(data))
    notify = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    notify.bind(str(tmp_path / "notify.sock"))
    notify.settimeout(GUARD_S)
    proc = subprocess.Popen(
        [sys.executable, "-m", "semiactive.cli", "run", "--config", str(config)],
        env={**os.environ, "NOTIFY_SOCKET": str(tmp_path / "notify.sock")},
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        while "READY=1" not in notify.recv(4096).decode():
            pass
        fifo_at(path)
        proc.send_signal(signal.SIGHUP)
        # wait for the outcome of the reload (its journal line), not for a time
        assert proc.stderr is not None
        seen: list[str] = []
        while not any("calibration reload" in line for line in seen):
            line = proc.stderr.readline()
            assert line, f"the daemon ended before the reload: {''.join(seen)}"
            seen.append(line)
        assert proc.poll() is None, "SIGHUP must not stop the daemon"
        proc.send_signal(signal.SIGTERM)
        _, rest = proc.communicate(timeout=GUARD_S)
        err = "".join(seen) + rest
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
        notify.close()
    assert proc.returncode == 0, err
    assert f"{path}: is a FIFO" in err and "calibration reload refused" in err
    assert "Traceback" not in err


@pytest.mark.timeout(GUARD_S)
def test_a_reload_stuck_in_the_file_system_is_refused_after_its_time_limit(
    sts_config_path: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # a read that never returns (a hung network file system): not a FIFO, so only the time
    # limit and the daemon thread protect the stop
    import semiactive.damper_file
    from semiactive.daemon import daemon as daemon_module

    path = tmp_path / "damper.yaml"
    write_map(path)
    cfg = _cfg(sts_config_path, tmp_path, path)
    hung = threading.Event()

    def stuck(_: Config) -> None:
        hung.wait()

    async def main() -> None:
        daemon = Daemon(cfg)
        stop, ready = asyncio.Event(), asyncio.Event()
        task = asyncio.create_task(daemon.run(stop, ready=ready.set))
        await ready.wait()
        monkeypatch.setattr(daemon_module, "RELOAD_TIMEOUT_S", 0.2)
        monkeypatch.setattr(semiactive.damper_file, "damper_map_for", stuck)
        assert not await daemon.reload_calibration()
        assert not await daemon.reload_calibration()  # the first one still hangs
        stop.set()
        summary = await task
        assert summary.reloads_refused == 2
        messages = [
            e["message"] for e in read_events(summary.log_files[0]) if e["kind"] == "reload"
        ]
        assert "calibration reload did not finish within 0.2 s (abandoned)" in messages[0]
        assert "the previous calibration reload is still running" in messages[1]

    try:
        asyncio.run(main())  # returns: nothing joins the hung thread
    finally:
        hung.set()
