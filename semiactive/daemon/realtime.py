"""Optional real-time set-up of the daemon process: each step tried, its outcome logged.

Like openpilot's ``config_realtime_process``: SCHED_FIFO priority, CPU affinity, a frozen and
tuned garbage collector (so a full collection never lands inside a cycle) and locked memory
(no page faults on the cycle path). Every step is optional and a refusal ("not permitted") is
logged, never fatal: the daemon runs the same without them, only with more jitter.

Threads started after :func:`configure_realtime` inherit SCHED_FIFO, so the daemon starts its
log-writer thread first.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import gc
import os
import sys

from semiactive.config import RealtimeConfig

SWITCH_INTERVAL_S = 0.00005

MCL_CURRENT = 1
MCL_FUTURE = 2


def _why(exc: OSError) -> str:
    if exc.errno in (1, 13):  # EPERM, EACCES
        return "not permitted"
    return exc.strerror or str(exc)


def configure_realtime(cfg: RealtimeConfig) -> dict[str, str]:
    """Apply ``cfg`` to the calling thread/process; returns ``{step: outcome}`` for the log.

    Also shortens the interpreter's GIL switch interval (5 ms by default): a log-writer thread
    holding the GIL would otherwise delay the cycle's wake-up by up to that long.
    """
    out: dict[str, str] = {}
    sys.setswitchinterval(SWITCH_INTERVAL_S)
    out["gil"] = f"switch interval {SWITCH_INTERVAL_S * 1e6:.0f} us"
    if cfg.cpu_affinity:
        try:
            os.sched_setaffinity(0, set(cfg.cpu_affinity))
            out["cpu_affinity"] = f"pinned to CPUs {sorted(cfg.cpu_affinity)}"
        except (OSError, AttributeError) as exc:
            why = _why(exc) if isinstance(exc, OSError) else "unsupported on this platform"
            out["cpu_affinity"] = f"not applied ({why})"
    if cfg.sched_fifo_priority > 0:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(cfg.sched_fifo_priority))
            out["sched_fifo"] = f"SCHED_FIFO priority {cfg.sched_fifo_priority}"
        except (OSError, AttributeError) as exc:
            why = _why(exc) if isinstance(exc, OSError) else "unsupported on this platform"
            out["sched_fifo"] = f"not applied ({why}); running SCHED_OTHER"
    if cfg.gc_freeze:
        gc.collect()
        # Everything alive now (modules, config, maps) leaves the collector's view; the young
        # generation threshold is raised so collections are rare and short.
        gc.freeze()
        gc.set_threshold(50_000, 50, 100)
        out["gc"] = f"frozen {gc.get_freeze_count()} objects, thresholds {gc.get_threshold()}"
    if cfg.lock_memory:
        try:
            libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
            if libc.mlockall(MCL_CURRENT | MCL_FUTURE) != 0:
                err = ctypes.get_errno()
                raise OSError(err, os.strerror(err))
            out["mlockall"] = "memory locked (MCL_CURRENT|MCL_FUTURE)"
        except OSError as exc:
            out["mlockall"] = f"not applied ({_why(exc)})"
    return out
