"""One HIL run: the vehicle node and the daemon on one bus, the scenario driven, both stopped.

Two transports, the same result (:class:`HilRun`, set up by :func:`run_config`):

* :func:`semiactive.hil.inprocess.run_virtual` -- one process on python-can's ``virtual`` bus:
  the daemon (:class:`~semiactive.daemon.daemon.Daemon`) on an asyncio loop, the node
  (:mod:`semiactive.hil_sim.node`) in a thread. Runs everywhere.
* :func:`semiactive.hil.twoprocess.run_processes` -- two processes on SocketCAN, exactly as a
  user runs them: ``semiactive run --config C --bus socketcan:CH --trigger sync|timer
  --log-dir D`` and ``semiactive sim node --scenario S --bus socketcan:CH [--lockstep]
  --json``. The daemon is waited for through the systemd notify protocol (``READY=1`` on a
  socket of ours in ``$NOTIFY_SOCKET``), stopped with SIGTERM once the node has finished.

Lockstep (``trigger: sync``): the node sends SYNC(k) and waits for the command of cycle k,
so both are deterministic and as fast as the CPUs allow. Real time (``trigger: timer``): both
run on their own fixed-rate clocks.

Afterwards the daemon's MCAP log is read back (:mod:`semiactive.hil.logread`) for the metrics,
the mode transitions and the receive-path rejections.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from semiactive.config import Config
from semiactive.errors import UserError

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
