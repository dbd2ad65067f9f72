"""Parent watch of the emulator's child processes: a child whose supervisor dies (or hangs) trips to safe.

Two independent signals (DESIGN, "The emulator's processes"):

* the kernel's parent-death signal (``prctl(PR_SET_PDEATHSIG)``, Linux, through ctypes): SIGTERM to the child
  the moment the thread that started it ends, however it ends (``kill -9`` included);
* an inherited descriptor whose other end only the parent holds (the loop's command socket, the rig's watch pipe):
  end-of-file on it is the parent's death; the loop also expects a heartbeat on it, so a *hung* parent (stopped,
  deadlocked) trips the loop too.

The channel between the dashboard and the loop is an anonymous ``AF_UNIX``/``SOCK_SEQPACKET`` socket pair created
by the parent and inherited by the loop only: no port, no path, nothing another process can open or send to.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import logging
import os
import signal
import socket
import sys
import time

__all__ = ["set_parent_death_signal", "parent_alive", "parent_going", "channel_pair", "realtime_priority",
           "REALTIME_PRIORITY", "HEARTBEAT", "MAX_MESSAGE"]

log = logging.getLogger(__name__)

#: the heartbeat message the dashboard sends the loop (not JSON: one byte, cheap to recognise)
HEARTBEAT = b"h"
#: largest message on the loop channel [bytes] (a telemetry sample is ~1 kB)
MAX_MESSAGE = 65536
_PR_SET_PDEATHSIG = 1


def set_parent_death_signal(sig: int = signal.SIGTERM, expected_parent: int | None = None) -> bool:
    """Ask the kernel to send ``sig`` to this process when its parent (the thread that started it) ends.

    Returns False where prctl is not available (not Linux). If ``expected_parent`` is given and the parent is
    already gone (it died before the call: this process was re-parented), ``sig`` is raised at once.
    """
    ok = False
    name = ctypes.util.find_library("c")
    if name is not None and hasattr(os, "getppid"):
        try:
            libc = ctypes.CDLL(name, use_errno=True)
            ok = libc.prctl(_PR_SET_PDEATHSIG, int(sig), 0, 0, 0) == 0
        except (OSError, AttributeError) as exc:
            log.debug("prctl(PR_SET_PDEATHSIG) unavailable: %s", exc)
    if expected_parent is not None and not parent_alive(expected_parent):
        os.kill(os.getpid(), sig)
    return ok


def parent_alive(expected_parent: int) -> bool:
    """True while this process's parent is still ``expected_parent`` (a dead parent re-parents the child)."""
    return os.getppid() == expected_parent


def channel_pair() -> tuple[socket.socket, socket.socket]:
    """(parent end, child end) of a fresh anonymous ``SOCK_SEQPACKET`` pair (message boundaries kept, EOF when
    the other end's last holder is gone); the parent end is non-blocking."""
    parent, child = socket.socketpair(socket.AF_UNIX, socket.SOCK_SEQPACKET)
    parent.setblocking(False)
    return parent, child


#: SCHED_FIFO priority of the loop process (1–99; above every normal process, below the kernel's own threads)
REALTIME_PRIORITY = 20
#: the interpreter's thread switch interval in a real-time process [s] (Python's default is 5 ms: a helper thread
#: such as the Parquet log writer, converting a second of samples, could hold the GIL that long inside a tick)
SWITCH_INTERVAL = 2e-4


def realtime_priority(priority: int = REALTIME_PRIORITY) -> str:
    """Give this process a real-time scheduling class, as a rig's control loop should have: ``SCHED_FIFO`` at
    ``priority`` where allowed (root or CAP_SYS_NICE), else the best nice value allowed; returns what it got.

    The loop sleeps most of each period (a 100 Hz tick takes well under 1 ms), so a real-time class costs the
    other processes little; what it buys is a tick that is not delayed by the page's web server, the browser or
    a load test sharing the cores. The kernel's real-time throttling (``sched_rt_runtime_us``, 95 % by default)
    still bounds a runaway loop. Where neither is permitted the loop runs at normal priority (logged). In every
    case the interpreter's switch interval becomes :data:`SWITCH_INTERVAL`, so no other thread of the process
    holds the GIL for more than that while the loop's thread waits for it.
    """
    sys.setswitchinterval(SWITCH_INTERVAL)
    if hasattr(os, "sched_setscheduler"):
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
            return f"SCHED_FIFO {priority}"
        except (PermissionError, OSError) as exc:
            log.info("emulator loop: no real-time scheduling (%s); trying a higher nice priority", exc)
    try:
        os.setpriority(os.PRIO_PROCESS, 0, -10)
        return "nice -10"
    except (PermissionError, OSError) as exc:
        log.info("emulator loop: runs at normal priority (%s)", exc)
        return "normal"


def parent_going(parent_pid: int, since: float, channel: socket.socket | None = None, wait: float = 1.0) -> bool:
    """True if the parent is gone within ``wait`` [s] of a SIGTERM received at ``since`` (monotonic [s]): it is
    no longer this process's parent, or ``channel`` (whose other end only the parent holds) has reached its end.

    The parent-death signal comes when the thread that started this process ends; while the rest of a killed
    multi-threaded parent is still going down, getppid() still names it and its descriptors are still open, so a
    SIGTERM with the parent seemingly alive is judged only after this wait. The parent's ordinary stop is the
    'stop' command, not SIGTERM, so the wait is only paid by a SIGTERM from someone else. Messages still
    queued on ``channel`` are discarded (the process is stopping).
    """
    while True:
        if not parent_alive(parent_pid) or (channel is not None and _channel_ended(channel)):
            return True
        if time.monotonic() >= since + wait:
            return False
        time.sleep(0.002)


def _channel_ended(channel: socket.socket) -> bool:
    """Drain ``channel`` (non-blocking); True at its end of file."""
    while True:
        try:
            data = channel.recv(MAX_MESSAGE, socket.MSG_DONTWAIT)
        except (BlockingIOError, InterruptedError):
            return False
        except OSError:  # reset or closed: the other end is gone
            return True
        if not data:
            return True
