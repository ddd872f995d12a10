"""The in-process HIL transport: daemon and vehicle node in this process on a ``virtual`` bus.

The daemon runs on this asyncio loop, the node (:mod:`semiactive.hil_sim.node`) in a thread;
the run's result is a :class:`~semiactive.hil.runner.HilRun` like the two-process transport's
(:mod:`semiactive.hil.twoprocess`).
"""

from __future__ import annotations

import asyncio
import contextlib
import itertools
import os
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import can

from semiactive.config import BusConfig, Config
from semiactive.daemon.daemon import Daemon, RunSummary
from semiactive.hil.runner import HilError, HilRun, Progress, run_config
from semiactive.hil_sim.scenario import Scenario

_CHANNEL_NUMBERS = itertools.count(1)
"""Numbers the virtual bus channels of this process's HIL runs."""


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
    live: Any = None,
    node_bus: Callable[[can.BusABC], Any] | None = None,
) -> HilRun:
    """Daemon and node in this process on a fresh ``virtual`` bus channel.

    ``kill_daemon_at`` [s, simulated]: the daemon goes dead at that time (it stops sending and
    receiving at once, like a killed process: no failsafe command, no goodbye);
    ``restart_daemon_after`` [s, simulated] later a new daemon is started on the bus;
    ``live``: a :class:`~semiactive.daemon.live.LiveView` for the (first) daemon.
    ``node_bus`` wraps the node's bus (e.g. a man in the middle that adds forged frames: the
    SecOC tests); it gets the bus and returns what the node sends to and receives from.
    """
    # short (an interface name canplayer takes, < 16 characters, for `log export`) and unique
    # in this process (a virtual bus channel is per process)
    channel = channel or f"hil{os.getpid()}-{next(_CHANNEL_NUMBERS)}"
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
            live,
            node_bus,
        )
    )


class _KillableBus(can.BusABC):
    """A bus the daemon uses that can be cut dead (a killed process sends nothing more)."""

    def __init__(self, bus: can.BusABC) -> None:
        super().__init__(channel=bus.channel_info)
        self._bus = bus
        self.channel_info = bus.channel_info
        self.dead = False

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        if not self.dead:
            self._bus.send(msg, timeout)

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        msg = self._bus.recv(timeout)
        return (None if self.dead else msg), False

    def fileno(self) -> int:
        return -1  # no fd: the notifier reads in its thread, where dead takes effect at once

    def shutdown(self) -> None:
        super().shutdown()
        self._bus.shutdown()


_Started = tuple[Daemon, asyncio.Event, tuple[asyncio.Task[RunSummary], dict[str, _KillableBus]]]


async def _start_daemon(cfg: Config, log_dir: Path, run_name: str, live: Any = None) -> _Started:
    holder: dict[str, _KillableBus] = {}

    def factory(bus_cfg: BusConfig) -> can.BusABC:
        wrapped = _KillableBus(can.Bus(channel=bus_cfg.channel, interface="virtual"))
        holder["bus"] = wrapped
        return wrapped

    daemon = Daemon(cfg, bus_factory=factory, log_dir=log_dir, live=live)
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
    live: Any = None,
    wrap_node_bus: Callable[[can.BusABC], Any] | None = None,
) -> HilRun:

    from semiactive.hil_sim.node import LockstepClock, RealtimeClock, VehicleNodeCore

    daemon, stop, (task, holder) = await _start_daemon(cfg, log_dir, "first", live)
    daemons = [(daemon, stop, task, holder)]
    node_bus = can.Bus(channel=channel, interface="virtual")
    node_side: Any = wrap_node_bus(node_bus) if wrap_node_bus is not None else node_bus
    core = VehicleNodeCore(
        cfg, scenario, db=daemon.loaded.database, secoc_key=daemon.loaded.secoc_key
    )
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
            core, node_side, reply_timeout=reply_timeout, progress=on_progress, progress_every=every
        )
        if lockstep
        else RealtimeClock(core, node_side, progress=on_progress, progress_every=every)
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
