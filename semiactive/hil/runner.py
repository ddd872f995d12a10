"""One HIL run: the vehicle node and the daemon on one bus, the scenario driven, both stopped.

Two ways, the same result (:class:`HilRun`):

* :func:`run_virtual` -- one process on python-can's ``virtual`` bus: the daemon
  (:class:`~semiactive.daemon.daemon.Daemon`) on an asyncio loop, the node
  (:mod:`semiactive.hil_sim.node`) in a thread. Runs everywhere.
* :func:`run_processes` -- two processes on SocketCAN, exactly as a user runs them:
  ``semiactive run --config C --bus socketcan:CH --trigger sync|timer --log-dir D`` and
  ``semiactive sim node --scenario S --bus socketcan:CH [--lockstep] --json``. The daemon is
  waited for through the systemd notify protocol (``READY=1`` on a socket of ours in
  ``$NOTIFY_SOCKET``), stopped with SIGTERM once the node has finished.

Lockstep (``trigger: sync``): the node sends SYNC(k) and waits for the command of cycle k,
so both are deterministic and as fast as the CPUs allow. Real time (``trigger: timer``): both
run on their own fixed-rate clocks.

Afterwards the daemon's MCAP log is read back (:mod:`semiactive.hil.logread`) for the metrics,
the mode transitions and the receive-path rejections.
"""

from __future__ import annotations

import asyncio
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
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from semiactive.config import Config
from semiactive.errors import UserError
from semiactive.hil_sim.scenario import Scenario

Progress = Callable[[str], None]


class HilError(UserError):
    """A HIL run could not be carried out (a process failed, nothing answered, ...)."""


@dataclass
class HilRun:
    """What one HIL run produced."""

    controller: str
    scenario: str
    bus: str
    lockstep: bool
    log_files: list[Path]
    node: dict[str, Any]
    """:meth:`semiactive.hil_sim.node.NodeStats.as_dict` of the node."""
    daemon: dict[str, Any]
    """:meth:`semiactive.daemon.daemon.RunSummary.as_dict` (in-process) or the daemon's
    stderr summary line (processes)."""
    rejections: dict[str, int] = field(default_factory=dict)
    """Frames the daemon's receive path rejected, by ``MESSAGE:reason``."""
    rejections_source: str = ""
    """``daemon`` (its own counters), ``log replay`` (re-checked from its log), or empty."""
    wall_time: float = 0.0


def run_config(cfg: Config, controller: str, *, lockstep: bool, bus: str) -> Config:
    """``cfg`` set up for a HIL run: controller kind, trigger (sync in lockstep), the bus."""
    interface, _, channel = bus.partition(":")
    ctl = cfg.controller.model_copy(
        update={"kind": controller, "trigger": "sync" if lockstep else "timer"}
    )
    bus_cfg = cfg.bus.model_copy(update={"interface": interface, "channel": channel})
    rt = cfg.realtime.model_copy(update={"sched_fifo_priority": 0, "lock_memory": False})
    return cfg.model_copy(update={"controller": ctl, "bus": bus_cfg, "realtime": rt})


# ---- one process, virtual bus -----------------------------------------------------------


def run_virtual(
    cfg: Config,
    scenario: Scenario,
    controller: str,
    log_dir: Path,
    *,
    lockstep: bool = True,
    channel: str | None = None,
    reply_timeout: float = 1.0,
    kill_daemon_at: float | None = None,
    restart_daemon_after: float | None = None,
    progress: Progress | None = None,
) -> HilRun:
    """Daemon and node in this process on a fresh ``virtual`` bus channel.

    ``kill_daemon_at`` [s, simulated]: the daemon goes dead at that time (it stops sending and
    receiving at once, like a killed process: no failsafe command, no goodbye);
    ``restart_daemon_after`` [s, simulated] later a new daemon is started on the bus.
    """
    channel = channel or f"hil-{os.getpid()}-{time.monotonic_ns()}"
    rcfg = run_config(cfg, controller, lockstep=lockstep, bus=f"virtual:{channel}")
    log_dir.mkdir(parents=True, exist_ok=True)
    t0 = time.monotonic()
    return asyncio.run(
        _run_virtual(
            rcfg,
            scenario,
            log_dir,
            lockstep,
            channel,
            reply_timeout,
            kill_daemon_at,
            restart_daemon_after,
            progress,
            t0,
        )
    )


class _KillableBus:
    """A bus the daemon uses that can be cut dead (a killed process sends nothing more)."""

    def __init__(self, bus: Any) -> None:
        self._bus = bus
        self.dead = False

    def send(self, msg: Any, timeout: float | None = None) -> None:
        if not self.dead:
            self._bus.send(msg, timeout)

    def recv(self, timeout: float | None = None) -> Any:
        msg = self._bus.recv(timeout)
        return None if self.dead else msg

    def fileno(self) -> int:
        return -1

    def shutdown(self) -> None:
        self._bus.shutdown()

    def __getattr__(self, name: str) -> Any:
        return getattr(self._bus, name)


async def _start_daemon(cfg: Config, log_dir: Path, run_name: str) -> tuple[Any, Any, Any]:
    import can

    from semiactive.daemon.daemon import Daemon

    holder: dict[str, _KillableBus] = {}

    def factory(bus_cfg: Any) -> Any:
        wrapped = _KillableBus(can.Bus(channel=bus_cfg.channel, interface="virtual"))
        holder["bus"] = wrapped
        return wrapped

    daemon = Daemon(cfg, bus_factory=factory, log_dir=log_dir)
    stop = asyncio.Event()
    ready = asyncio.Event()
    task = asyncio.get_running_loop().create_task(daemon.run(stop, ready=ready.set))
    waiter = asyncio.ensure_future(ready.wait())
    done, _ = await asyncio.wait({task, waiter}, return_when=asyncio.FIRST_COMPLETED)
    if task in done:
        waiter.cancel()
        task.result()  # raises the daemon's start-up error
        raise HilError("the daemon stopped before it was ready")
    _ = run_name
    return daemon, stop, (task, holder)


async def _run_virtual(
    cfg: Config,
    scenario: Scenario,
    log_dir: Path,
    lockstep: bool,
    channel: str,
    reply_timeout: float,
    kill_at: float | None,
    restart_after: float | None,
    progress: Progress | None,
    t0: float,
) -> HilRun:
    import can

    from semiactive.hil_sim.node import LockstepClock, RealtimeClock, VehicleNodeCore

    daemon, stop, (task, holder) = await _start_daemon(cfg, log_dir, "first")
    daemons = [(daemon, stop, task, holder)]
    node_bus = can.Bus(channel=channel, interface="virtual")
    core = VehicleNodeCore(cfg, scenario, db=daemon.loaded.database)
    loop = asyncio.get_running_loop()
    node_stop = threading.Event()
    events: dict[str, bool] = {"killed": False, "restart": False}

    def on_progress(c: VehicleNodeCore) -> None:
        if progress is not None:
            progress(f"{cfg.controller.kind}: {c.t:.1f} / {scenario.total_duration:g} s")
        if kill_at is not None and not events["killed"] and c.t >= kill_at:
            events["killed"] = True
            holder["bus"].dead = True
        if (
            restart_after is not None
            and events["killed"]
            and not events["restart"]
            and c.t >= (kill_at or 0.0) + restart_after
        ):
            events["restart"] = True
            fut = asyncio.run_coroutine_threadsafe(
                _start_daemon(cfg, log_dir / f"restart-{len(daemons)}", "restart"), loop
            )
            d2, s2, (t2, h2) = fut.result(timeout=60)
            daemons.append((d2, s2, t2, h2))

    every = 1 if (kill_at is not None) else max(1, round(0.5 / core.dt))
    clock: Any = (
        LockstepClock(
            core, node_bus, reply_timeout=reply_timeout, progress=on_progress, progress_every=every
        )
        if lockstep
        else RealtimeClock(core, node_bus, progress=on_progress, progress_every=every)
    )
    try:
        stats = await asyncio.to_thread(clock.run, node_stop)
    finally:
        node_stop.set()
        for _, s, _, _ in daemons:
            s.set()
        summaries = []
        for d, _, t, h in daemons:
            with contextlib.suppress(Exception):
                summaries.append(await t)
            _ = (d, h)
        node_bus.shutdown()
    files: list[Path] = []
    rejections: dict[str, int] = {}
    for d, _, _, _ in daemons:
        if d.runlog is not None:
            files.extend(Path(p) for p in d.runlog.files)
        for (msg_name, reason), n in d.io.receiver.rejections.items():
            key = f"{msg_name}:{reason.value}"
            rejections[key] = rejections.get(key, 0) + n
    return HilRun(
        controller=cfg.controller.kind,
        scenario=scenario.name,
        bus=f"virtual:{channel}",
        lockstep=lockstep,
        log_files=files,
        node=stats.as_dict(),
        daemon=summaries[0].as_dict() if summaries else {},
        rejections=rejections,
        rejections_source="daemon",
        wall_time=time.monotonic() - t0,
    )


# ---- two processes, SocketCAN -------------------------------------------------------------


def write_run_config(cfg: Config, path: Path) -> Path:
    """Write ``cfg`` as a YAML file ``semiactive run --config`` accepts (paths made absolute)."""
    data = cfg.model_dump(mode="json")
    data.pop("source", None)
    data["vehicle"]["damper_map"] = cfg.resolve_ref(cfg.vehicle.damper_map, absolute=True)
    data["dbc"] = cfg.resolve_ref(cfg.dbc, absolute=True)
    path.write_text(yaml.safe_dump(data, sort_keys=False), encoding="utf-8")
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
) -> HilRun:
    """``semiactive run`` and ``semiactive sim node`` as two processes on SocketCAN ``channel``.

    ``kill_daemon_at`` [s, simulated, as the node reports it]: SIGKILL the daemon (no failsafe
    command, no goodbye); ``restart_daemon_after`` [s, wall clock] later start a new one.
    """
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
        if kill_daemon_at is not None:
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

    rejections = logread.rejections_from_events(files)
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
