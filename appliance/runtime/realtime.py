"""Real-time set-up of the motion loop: SCHED_FIFO, locked memory, garbage collection kept
out of the tick.

Each step is attempted and its outcome logged in plain words; none is required, because a
motion process that refuses to run without real-time rights would leave the wearer with no
e-stop handling at all. On the appliance the systemd unit grants the rights.
"""

from __future__ import annotations

import contextlib
import ctypes
import ctypes.util
import gc
import logging
import os
import sys
from dataclasses import dataclass

log = logging.getLogger(__name__)

_MCL_CURRENT = 1
_MCL_FUTURE = 2
_MCL_ONFAULT = 4  # Linux >= 4.4
#: GIL hand-over interval: another thread (log writer, gpiozero, speech in the demo) may hold
#: the GIL this long before the woken loop thread gets it (CPython's default is 5 ms).
SWITCH_INTERVAL_S = 0.0005


@dataclass(frozen=True)
class RealtimeStatus:
    sched_fifo: bool
    memory_locked: bool
    detail: str


def enter_realtime(priority: int, lock_memory: bool) -> RealtimeStatus:
    """Call from the loop thread: SCHED_FIFO applies to the calling thread only."""
    notes = []
    fifo = False
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
        fifo = True
        notes.append(f"SCHED_FIFO priority {priority}")
    except (OSError, AttributeError) as exc:
        notes.append(f"no SCHED_FIFO ({getattr(exc, 'strerror', None) or exc}): running with "
                     "normal priority, ticks may be late under load")
    locked = False
    if lock_memory:
        try:
            libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
            # MCL_ONFAULT locks each page when it is first touched instead of faulting in
            # every mapped page of every shared library at once (numpy's OpenBLAS alone maps
            # tens of MB the loop never runs): the pages the loop uses, touched during
            # start-up and the first ticks, stay resident, and RSS stays ~45 MB instead of
            # ~160 MB. Kernels without MCL_ONFAULT (EINVAL) get the classic full lock.
            if libc.mlockall(_MCL_CURRENT | _MCL_FUTURE | _MCL_ONFAULT) == 0:
                locked = True
                notes.append("memory locked (on fault)")
            elif libc.mlockall(_MCL_CURRENT | _MCL_FUTURE) == 0:
                locked = True
                notes.append("memory locked")
            else:
                err = ctypes.get_errno()
                notes.append(f"mlockall failed ({os.strerror(err)}): a page fault may stall "
                             "a tick")
        except OSError as exc:
            notes.append(f"mlockall unavailable ({exc})")
    sys.setswitchinterval(SWITCH_INTERVAL_S)
    detail = "; ".join(notes)
    log.log(logging.INFO if fifo and (locked or not lock_memory) else logging.WARNING,
            "motion loop real-time set-up: %s", detail)
    return RealtimeStatus(fifo, locked, detail)


def freeze_garbage() -> None:
    """Stop automatic collection (it could run inside a tick) and move everything allocated
    during start-up into the permanent generation so later collections stay small."""
    gc.collect()
    gc.disable()
    gc.freeze()


def collect_young() -> None:
    """Young-generation collection, called after the tick's frame is on the bus."""
    gc.collect(0)


def leave_realtime() -> None:
    gc.enable()
    with contextlib.suppress(OSError, AttributeError):
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))


def try_thread_priority(priority: int) -> bool:
    """Make the calling thread SCHED_FIFO at ``priority`` if permitted (quietly otherwise).

    Used for the helper threads that share the interpreter lock with the loop (run-log
    writer, the in-process simulator of the demo): a normal-priority thread preempted by
    other processes while holding the lock would stall the real-time loop behind it.
    """
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except (OSError, AttributeError):
        return False
    return True
