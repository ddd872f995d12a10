"""Blocking work off the event loop that can never hold up the daemon's stop.

``loop.run_in_executor(None, ...)`` runs on asyncio's default executor, whose worker threads
are joined by ``asyncio.run()`` (``shutdown_default_executor``) and at interpreter exit. A
SIGHUP reload blocked in ``open()`` of a FIFO (issue 14 item 11) therefore made SIGTERM hang
forever although the loop itself had stopped. :func:`run_off_loop` runs the call in its own
*daemon* thread instead and awaits it with a time limit: on timeout the caller gets
:class:`OffLoopTimeout` at once, and the thread, if it stays blocked, is abandoned (nothing
joins it; a daemon thread does not keep the process alive).
"""

from __future__ import annotations

import asyncio
import contextlib
import threading
from collections.abc import Callable
from typing import TypeVar

T = TypeVar("T")


class OffLoopTimeout(TimeoutError):
    """The call did not finish within its time limit (its thread is abandoned)."""


class OffLoopBusy(RuntimeError):
    """The previous call of this runner is still running (blocked): a new one is not started."""


class OffLoopRunner:
    """One call at a time in a daemon thread, awaited with a time limit.

    One at a time: when a call is stuck (a hung NFS read) every further request would otherwise
    leave another stuck thread behind; instead it is refused with :class:`OffLoopBusy`.
    """

    def __init__(self, name: str) -> None:
        self.name = name
        self._thread: threading.Thread | None = None

    @property
    def busy(self) -> bool:
        """A previous call's thread is still running."""
        return self._thread is not None and self._thread.is_alive()

    async def run(self, fn: Callable[[], T], timeout_s: float) -> T:
        """``fn()`` in a daemon thread; its result, its exception, or :class:`OffLoopTimeout`
        after ``timeout_s`` seconds (:class:`OffLoopBusy` if the previous call still runs)."""
        if self.busy:
            raise OffLoopBusy(f"the previous {self.name} is still running")
        loop = asyncio.get_running_loop()
        done: asyncio.Future[T] = loop.create_future()

        def deliver(ok: bool, value: object) -> None:
            if done.done():  # timed out or cancelled meanwhile: nobody waits any more
                return
            if ok:
                done.set_result(value)  # type: ignore[arg-type]
            else:
                assert isinstance(value, BaseException)
                done.set_exception(value)

        def work() -> None:
            try:
                result: tuple[bool, object] = (True, fn())
            except BaseException as exc:  # handed to the awaiting task, which decides
                result = (False, exc)
            # the loop may have closed while fn() blocked: then there is nobody to tell
            with contextlib.suppress(RuntimeError):
                loop.call_soon_threadsafe(deliver, *result)

        self._thread = threading.Thread(target=work, name=f"semiactive-{self.name}", daemon=True)
        self._thread.start()
        try:
            return await asyncio.wait_for(done, timeout_s)
        except TimeoutError:
            raise OffLoopTimeout(
                f"{self.name} did not finish within {timeout_s:g} s (abandoned)"
            ) from None
