"""The operating system's real-time levers, with no ROS: memory lock, CPU affinity, SCHED_FIFO,
frozen garbage collector. Each may be refused on a user's machine (no privilege, no rlimit,
another platform); then the default stays, with one warning naming the lever and why.
"""

from __future__ import annotations

import gc
import os
import threading
from typing import Callable, Sequence


def apply(p, warn: Callable[[str], object]) -> str:
    """Apply the real-time levers of a node's parameters ``p`` (:class:`LoopParameters`), once its
    models are loaded: memory lock, CPU affinity, SCHED_FIFO priority, frozen garbage
    collector. What the node runs under, as text; each lever the system refuses leaves the
    default in place with one warning naming it and why (never an error)."""
    done = []
    if getattr(p, "lock_memory", False):
        refused = lock_memory()
        done.append("memory locked" if refused is None else "memory not locked")
        if refused:
            warn(f"lock_memory: mlockall refused ({refused}); pages may be swapped out")
    cpus = tuple(getattr(p, "cpu_affinity", ()))
    if cpus:
        refused = pin_threads(cpus)
        done.append(f"CPUs {','.join(map(str, cpus))}" if refused is None else "any CPU")
        if refused:
            warn(f"cpu_affinity: {refused}; running on any CPU")
    priority = getattr(p, "sched_priority", 0)
    scheduling = real_time_priority(priority)
    if priority and not scheduling.startswith("SCHED_FIFO"):
        warn(f"running under {scheduling}")
    if getattr(p, "freeze_gc", False):
        # The start-up objects (models, rclpy, numpy, scipy) leave the collector: its full
        # passes over them took 15 ms here (measured), a burst of late ticks each time.
        gc.collect()
        gc.freeze()
        done.append("GC frozen")
    return ", ".join([scheduling, *done])


def lock_memory() -> str | None:
    """``mlockall(MCL_CURRENT | MCL_FUTURE)``: no page of this process is swapped out or
    faulted in again later. None when done, else why not (no privilege, RLIMIT_MEMLOCK)."""
    import ctypes

    try:
        libc = ctypes.CDLL(None, use_errno=True)
        if libc.mlockall(1 | 2) == 0:  # MCL_CURRENT | MCL_FUTURE (Linux)
            return None
        return os.strerror(ctypes.get_errno())
    except (OSError, AttributeError) as err:  # no libc symbol on this platform
        return str(err)


def pin_threads(cpus: Sequence[int]) -> str | None:
    """Restrict every thread of this process (later ones inherit it) to ``cpus``. None when
    done, else why not."""
    try:
        allowed = os.sched_getaffinity(0)
        if not set(cpus) <= allowed:
            missing = sorted(set(cpus) - allowed)
            return f"CPUs {missing} are not available (allowed: {sorted(allowed)})"
        for tid in os.listdir("/proc/self/task"):
            os.sched_setaffinity(int(tid), cpus)
    except (OSError, AttributeError) as err:
        return getattr(err, "strerror", None) or str(err)
    return None


def real_time_priority(priority: int) -> str:
    """Put every thread of this process (rclpy's and the DDS threads, which exist by now;
    later ones inherit it) under SCHED_FIFO at ``priority``, the main (loop) thread one below:
    SCHED_FIFO threads of one priority never preempt each other, and a message must reach the
    loop's queue (a DDS thread) while the loop thread runs. What the process runs under. On
    two cores a flood from another process cut the plant to 82 % of its rate at normal
    priority and left it at 100 % under SCHED_FIFO 50 (measured). Where the system refuses
    (no CAP_SYS_NICE, no RLIMIT_RTPRIO), the normal scheduler stays and the text says why."""
    if priority == 0:
        return "SCHED_OTHER"
    main = threading.get_native_id()
    try:
        for tid in os.listdir("/proc/self/task"):
            own = max(priority - 1, 1) if int(tid) == main else priority
            os.sched_setscheduler(int(tid), os.SCHED_FIFO, os.sched_param(own))
    except (OSError, AttributeError) as err:  # AttributeError: no sched_* on this platform
        return f"SCHED_OTHER (SCHED_FIFO {priority} refused: {getattr(err, 'strerror', err)})"
    return f"SCHED_FIFO {priority}"
