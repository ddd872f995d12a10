"""The two-process HIL transport: ``semiactive run`` and ``semiactive sim node`` on SocketCAN.

Both are started as a user starts them (the daemon waited for through the systemd notify
protocol, stopped with SIGTERM once the node has finished); the run's result is a
:class:`~semiactive.hil.runner.HilRun` like the in-process transport's
(:mod:`semiactive.hil.inprocess`).
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import yaml

from semiactive.atomic import write_text_atomic
from semiactive.config import Config
from semiactive.hil.runner import HilError, HilRun, Progress, run_config
from semiactive.hil_sim.scenario import Scenario


def write_run_config(cfg: Config, path: Path) -> Path:
    """Write ``cfg`` as a YAML file ``semiactive run --config`` accepts (paths made absolute)."""
    data = cfg.model_dump(mode="json")
    data.pop("source", None)
    data["vehicle"]["damper_map"] = cfg.resolve_ref(cfg.vehicle.damper_map, absolute=True)
    data["dbc"] = cfg.resolve_ref(cfg.dbc, absolute=True)
    if cfg.security.key_file:  # the SecOC key file's path (never the key)
        data["security"]["key_file"] = str(cfg.resolve_path(cfg.security.key_file).resolve())
    write_text_atomic(path, yaml.safe_dump(data, sort_keys=False))
    return path


def _semiactive_cmd() -> list[str]:
    return [sys.executable, "-m", "semiactive.cli"]


class _NotifySocket:
    """A datagram socket standing in for systemd: collects ``READY=1`` from the daemon.

    An abstract socket (``@name`` in ``$NOTIFY_SOCKET``): no file, so it also works where the
    temporary directory is on a file system without sockets (9p in the vcan guest).
    """

    def __init__(self) -> None:
        self.name = f"semiactive-hil-{os.getpid()}-{time.monotonic_ns()}"
        self.address = "@" + self.name
        self.sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
        self.sock.bind(b"\0" + self.name.encode())
        self.sock.settimeout(0.2)

    def wait_ready(self, proc: subprocess.Popen[bytes], timeout: float) -> None:
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if proc.poll() is not None:
                raise HilError(f"the daemon exited with status {proc.returncode} before READY")
            try:
                data = self.sock.recv(4096)
            except TimeoutError:
                continue
            if b"READY=1" in data.split(b"\n"):
                return
        raise HilError(f"the daemon did not report READY=1 within {timeout:g} s")

    def close(self) -> None:
        self.sock.close()


def run_processes(
    cfg: Config,
    scenario_path: Path,
    scenario: Scenario,
    controller: str,
    log_dir: Path,
    *,
    channel: str = "vcan0",
    lockstep: bool = True,
    duration: float | None = None,
    reply_timeout: float = 2.0,
    startup_timeout: float = 120.0,
    kill_daemon_at: float | None = None,
    restart_daemon_after: float | None = None,
    lost_poll: float | None = None,
    progress: Progress | None = None,
    actions: Sequence[tuple[float, Callable[[], object]]] = (),
) -> HilRun:
    """``semiactive run`` and ``semiactive sim node`` as two processes on SocketCAN ``channel``.

    ``kill_daemon_at`` [s, simulated, as the node reports it]: SIGKILL the daemon (no failsafe
    command, no goodbye); ``restart_daemon_after`` [s, wall clock] later start a new one.
    ``actions``: ``(t, fn)``: call ``fn()`` once the node reports simulated time >= ``t`` [s]
    (another node on the bus: ``cansend``, ``cangen``); not together with ``kill_daemon_at``.
    """
    if actions and kill_daemon_at is not None:
        raise ValueError("actions and kill_daemon_at cannot be combined")
    log_dir.mkdir(parents=True, exist_ok=True)
    bus = f"socketcan:{channel}"
    rcfg = run_config(cfg, controller, lockstep=lockstep, bus=bus)
    t0 = time.monotonic()
    with tempfile.TemporaryDirectory(prefix="semiactive-hil-") as tmp:
        tmpdir = Path(tmp)
        cfg_path = write_run_config(rcfg, tmpdir / "run.yaml")
        daemon_cmd = [
            *_semiactive_cmd(),
            "run",
            "--config",
            str(cfg_path),
            "--log-dir",
            str(log_dir),
        ]
        node_cmd = [
            *_semiactive_cmd(),
            "sim",
            "node",
            "--scenario",
            str(scenario_path),
            "--config",
            str(cfg_path),
            "--bus",
            bus,
            "--json",
            "--reply-timeout",
            f"{reply_timeout:g}",
            "--startup-timeout",
            f"{startup_timeout:g}",
        ]
        if lockstep:
            node_cmd.append("--lockstep")
        if kill_daemon_at is not None or actions:
            node_cmd += ["--progress", "0.01"]
        if lost_poll is not None:
            node_cmd += ["--lost-poll", f"{lost_poll:g}"]
        if duration is not None:
            node_cmd += ["--duration", f"{duration:g}"]
        notify = _NotifySocket()
        daemons: list[subprocess.Popen[bytes]] = []
        stderr_files: list[Any] = []

        def start_daemon() -> subprocess.Popen[bytes]:
            err = open(tmpdir / f"daemon-{len(daemons)}.err", "w+b")  # noqa: SIM115
            stderr_files.append(err)
            env = {**os.environ, "NOTIFY_SOCKET": notify.address}
            proc = subprocess.Popen(daemon_cmd, stdout=subprocess.DEVNULL, stderr=err, env=env)
            daemons.append(proc)
            notify.wait_ready(proc, startup_timeout)
            return proc

        node: subprocess.Popen[bytes] | None = None
        out = b""
        try:
            if progress:
                progress(f"{controller}: starting the daemon")
            start_daemon()
            if progress:
                progress(f"{controller}: daemon ready, starting the vehicle node")
            node = subprocess.Popen(node_cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
            watcher = _NodeWatcher(node, progress, controller)
            if kill_daemon_at is not None:
                watcher.wait_sim_time(kill_daemon_at)
                daemons[-1].send_signal(signal.SIGKILL)
                daemons[-1].wait()
                if restart_daemon_after is not None and node.poll() is None:
                    time.sleep(restart_daemon_after)
                    start_daemon()
            for at, action in sorted(actions, key=lambda a: a[0]):
                watcher.wait_sim_time(at)
                if node.poll() is None:
                    action()
            try:
                out, _ = node.communicate(
                    timeout=_node_timeout(scenario, duration, startup_timeout)
                )
            except subprocess.TimeoutExpired:
                raise HilError("the vehicle node did not finish in time") from None
            watcher.join()
            if node.returncode != 0:
                raise HilError(
                    f"the vehicle node failed (exit {node.returncode}): " + watcher.tail()
                )
        finally:
            if node is not None and node.poll() is None:
                node.kill()
                node.wait()
            summaries = [_stop_daemon(p, f) for p, f in zip(daemons, stderr_files, strict=True)]
            notify.close()
    node_stats = _last_json(out.decode(errors="replace"))
    files = sorted(log_dir.glob("*.mcap"))
    from semiactive.firmware_interface.codec import database_for
    from semiactive.hil import logread

    rejections = logread.rejections_from_status(files)
    source = "daemon"
    if rejections is None:
        db = database_for(rcfg)
        data = logread.read_run(files, db, keep_frames=True)
        rejections = logread.replay_rejections(data, db, rcfg, lockstep=lockstep)
        source = "log replay"
    return HilRun(
        controller=controller,
        scenario=scenario.name,
        bus=bus,
        lockstep=lockstep,
        log_files=files,
        node=node_stats,
        daemon={"stderr_summary": summaries},
        rejections=rejections,
        rejections_source=source,
        wall_time=time.monotonic() - t0,
    )


class _NodeWatcher:
    """Reads the node's stderr as it comes: progress lines (``sim node: t = ...``) and errors."""

    def __init__(
        self, proc: subprocess.Popen[bytes], progress: Progress | None, controller: str
    ) -> None:
        self.proc = proc
        self.lines: list[str] = []
        self.sim_time = 0.0
        self._cond = threading.Condition()
        self._progress = progress
        self._controller = controller
        self._thread = threading.Thread(target=self._read, daemon=True)
        self._thread.start()

    def _read(self) -> None:
        assert self.proc.stderr is not None
        for raw in self.proc.stderr:
            line = raw.decode(errors="replace").rstrip()
            with self._cond:
                self.lines.append(line)
                if line.startswith("sim node: t = "):
                    with contextlib.suppress(ValueError, IndexError):
                        self.sim_time = float(line.split()[4])
                    if self._progress is not None:
                        self._progress(f"{self._controller}: {line.removeprefix('sim node: ')}")
                self._cond.notify_all()
        with self._cond:
            self._cond.notify_all()

    def wait_sim_time(self, t: float) -> None:
        """Block until the node reports simulated time >= ``t`` [s] (or exits)."""
        with self._cond:
            while self.sim_time < t - 1e-9 and self.proc.poll() is None:
                self._cond.wait(0.2)

    def join(self) -> None:
        self._thread.join(timeout=10)

    def tail(self) -> str:
        return "\n".join(self.lines[-20:])


def _node_timeout(scenario: Scenario, duration: float | None, startup: float) -> float:
    sim = duration if duration is not None else scenario.total_duration
    # lockstep in an emulated guest runs ~50x slower than real time; never hang for ever
    return startup + 200.0 * sim + 60.0


def _stop_daemon(proc: subprocess.Popen[bytes], err: Any) -> str:
    if proc.poll() is None:
        proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(timeout=60)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
    err.seek(0)
    text = err.read().decode(errors="replace")
    err.close()
    lines = [ln for ln in text.splitlines() if ln.startswith("semiactive run:")]
    if proc.returncode not in (0, -signal.SIGKILL):
        return f"exit {proc.returncode}: {text.strip()[-1500:]}"
    return lines[-1] if lines else f"exit {proc.returncode}"


def _last_json(text: str) -> dict[str, Any]:
    for line in reversed(text.strip().splitlines()):
        line = line.strip()
        if line.startswith("{"):
            try:
                data = json.loads(line)
            except ValueError:
                continue
            if isinstance(data, dict):
                return data
    raise HilError(f"the vehicle node printed no JSON summary: {text.strip()[-500:]!r}")
