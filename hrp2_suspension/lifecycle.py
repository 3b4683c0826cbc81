"""How the project's processes stop.

* The command line (``hrp2-suspension``) and the functions that own node processes (bringup,
  ``run --graph``, record, replay, rejudge) install their own SIGINT and SIGTERM handlers
  (:func:`stop_signals`): ``signal.signal`` overrides a SIGINT inherited as ignored (a
  non-interactive shell starts its background jobs that way), and SIGTERM (systemd, ``docker
  stop``, launch's escalation) takes the same path as Ctrl-C, through the ``finally`` that stops
  the children.
* A node process handles both signals from its first line on (:func:`node_process_setup`, from
  ``hrp2_suspension/nodes/__init__.py``): while it is still importing, a signal ends it at once
  with exit code 0 (there is nothing to clean up yet); ``nodes.common.run_node`` then takes over.
* A node process started by :class:`hrp2_suspension.graph.Graph` runs in a process group of its
  own (a terminal's Ctrl-C reaches the parent only, which stops every child once) and asks Linux
  for SIGTERM when its parent dies (``PR_SET_PDEATHSIG``), so no node outlives even a SIGKILLed
  parent.

Only the standard library here: this module is imported before the slow imports.
"""

from __future__ import annotations

import contextlib
import os
import signal
import sys
import threading
from collections.abc import Iterator
from types import FrameType

STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)
# set by Graph in a child's environment: the pid the child must die with (PR_SET_PDEATHSIG)
PARENT_ENV = "HRP2_SUSPENSION_PARENT_PID"
PR_SET_PDEATHSIG = 1  # <linux/prctl.h>


class StopRequested(KeyboardInterrupt):
    """SIGINT or SIGTERM arrived (a KeyboardInterrupt, so ``except KeyboardInterrupt`` paths
    handle both signals alike)."""

    def __init__(self, signum: int) -> None:
        self.signum = signum
        self.name = signal.Signals(signum).name
        super().__init__(self.name)


class StopSignals:
    """The SIGINT/SIGTERM handler of a process that has something to stop.

    The first signal is remembered (``signum``) and, while ``raising``, raised as
    :class:`StopRequested` at once (or at the end of a :meth:`deferred` block). It is raised
    once only: later signals are just noted, so a stop under way (children being stopped, a bag
    being closed: each bounded by its own timeouts) is never cut short. Call :meth:`hold` first
    thing in a ``finally`` that stops something, and before a loop that spins rclpy (which then
    calls :meth:`check` on each turn).
    """

    def __init__(self, raising: bool = True) -> None:
        self.signum: int | None = None
        self.raising = raising
        self._depth = 0
        self._pending = False

    def __call__(self, signum: int, frame: FrameType | None) -> None:  # noqa: ARG002
        if self.signum is not None:
            return
        self.signum = signum
        if not self.raising:
            return
        if self._depth:
            self._pending = True
            return
        self.raising = False
        raise StopRequested(signum)

    @property
    def requested(self) -> bool:
        return self.signum is not None

    def hold(self) -> None:
        """From now on signals are only noted (:meth:`check` raises): first thing in a stop
        path, which must run to its end, and before a loop around rclpy's ``spin_once``, where
        an exception raised by the handler would land inside a callback or inside the C++
        side's calls into Python (message conversion), there to come out as an unrelated
        RuntimeError."""
        self.raising = False
        self._pending = False

    def check(self) -> None:
        if self.signum is not None:
            raise StopRequested(self.signum)

    @contextlib.contextmanager
    def deferred(self) -> Iterator[None]:
        """A signal inside the block is raised when the block ends (e.g. around a Popen and
        the bookkeeping of its pid, so that no child goes unrecorded)."""
        self._depth += 1
        try:
            yield
        finally:
            self._depth -= 1
        if not self._depth and self._pending:
            self._pending = False
            self.raising = False
            raise StopRequested(self.signum or signal.SIGTERM)


@contextlib.contextmanager
def stop_signals(raising: bool = True) -> Iterator[StopSignals]:
    """Install a :class:`StopSignals` for SIGINT and SIGTERM for the block; the previous
    handlers (whatever they were, SIG_IGN included) come back after it. Inside another such
    block the installed handler is shared (one per process: the outermost block, e.g. the
    CLI's main(), sees the signal that stopped an inner one). Outside the main thread (where
    Python cannot set handlers) the handler is returned uninstalled."""
    installed = signal.getsignal(signal.SIGTERM)
    if isinstance(installed, StopSignals):
        yield installed
        return
    handler = StopSignals(raising)
    if threading.current_thread() is not threading.main_thread():
        yield handler
        return
    previous = {sig: signal.signal(sig, handler) for sig in STOP_SIGNALS}
    try:
        yield handler
    finally:
        for sig, old in previous.items():
            signal.signal(sig, old if old is not None else signal.SIG_DFL)


def deferred() -> contextlib.AbstractContextManager[None]:
    """:meth:`StopSignals.deferred` of the installed handler, if one of ours is installed."""
    handler = signal.getsignal(signal.SIGTERM)
    if isinstance(handler, StopSignals):
        return handler.deferred()
    return contextlib.nullcontext()


def hold() -> None:
    """:meth:`StopSignals.hold` of the installed handler, if one of ours is installed."""
    handler = signal.getsignal(signal.SIGTERM)
    if isinstance(handler, StopSignals):
        handler.hold()


def check() -> None:
    """:meth:`StopSignals.check` of the installed handler, if one of ours is installed."""
    handler = signal.getsignal(signal.SIGTERM)
    if isinstance(handler, StopSignals):
        handler.check()


def _exit_at_once(signum: int, frame: FrameType | None) -> None:  # noqa: ARG001
    for stream in (sys.stdout, sys.stderr):
        with contextlib.suppress(Exception):  # a flush cut by the signal cannot be re-entered
            stream.flush()
    os._exit(0)


def set_parent_death_signal(sig: int = signal.SIGTERM) -> bool:
    """Ask Linux to send ``sig`` to this process when its parent (the thread that started it)
    dies. False where that is not available."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        return libc.prctl(PR_SET_PDEATHSIG, int(sig), 0, 0, 0) == 0
    except (OSError, AttributeError):
        return False


def node_process_setup() -> None:
    """First thing in a node process (``python -m hrp2_suspension.nodes.<name>``): SIGINT and
    SIGTERM end it with exit code 0 until ``run_node`` installs its own handlers; started by
    Graph (``PARENT_ENV`` set), it dies with its parent, and exits at once if the parent is
    already gone (it died between the fork and the prctl)."""
    for sig in STOP_SIGNALS:
        signal.signal(sig, _exit_at_once)
    parent = os.environ.get(PARENT_ENV, "")
    if parent.isdigit():
        set_parent_death_signal(signal.SIGTERM)
        if os.getppid() != int(parent):
            os._exit(0)


def resident_mb(pid: int | str = "self") -> float | None:
    """Resident memory of process ``pid`` (this one by default), MB, from /proc; None where
    it cannot be read (the process gone, no /proc)."""
    try:
        with open(f"/proc/{pid}/statm", "rb") as f:
            return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 1e6
    except (OSError, IndexError, ValueError):
        return None


def node_pids(domain_id: int | str) -> list[int]:
    """Pids of the project's node processes running on ROS domain ``domain_id`` (read from
    /proc: what a stop left behind, if anything)."""
    from pathlib import Path

    needle = f"ROS_DOMAIN_ID={domain_id}\0".encode()
    pids = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            if (b"hrp2_suspension.nodes." in (entry / "cmdline").read_bytes()
                    and needle in (entry / "environ").read_bytes() + b"\0"):
                pids.append(int(entry.name))
        except OSError:  # gone meanwhile, or not ours to read
            continue
    return pids
