"""Real-time settings of the streaming nodes: FIFO scheduling and a quiet garbage collector.

Why (benchmarks/stream.py, 100 Hz lockstep): the tens-of-ms outliers of the command
period were stalls of whole steps, where the plant had published its tick but the
player answered it 20-300 ms later (or the plant took the command that late). Each
process is idle between ticks and needs well under 1 ms per tick, so the stall is
the time the kernel leaves a woken, ready thread waiting behind other busy processes
(2 cores, the recorder, the solver, an unrelated test run); the garbage collector,
triggered in the middle of a tick, was preempted too and its pauses read 8-25 ms.

Real-time scheduling is opt-in, as in ros2_control: ``thread_priority`` is 0 by
default (node parameters and ``config/*.yaml``). On two cores two real-time nodes
that do not sleep starve every ordinary process, the recorder and the solver first
(README "Reliability": the mechanism and its measurements).

``thread_priority`` > 0 puts the calling thread (and the threads it starts later)
in SCHED_FIFO at that priority, as ros2_control's controller manager does: a woken
thread then runs at once, ahead of every ordinary process. Each thread sleeps
between ticks. A thread that does not (the plant's loop at real_time_factor 0,
as fast as possible) must not be real-time: the kernel would throttle every
real-time thread of that CPU for the rest of its period once they use 95 % of it
(sched_rt_runtime_us; "sched: RT throttling activated"). Where the process may
not (no CAP_SYS_NICE, no rtprio limit) it says so once and runs on.

``quiet_gc()``: moves every object alive after start-up into the permanent
generation (``gc.freeze``), so that the collections during a stream scan only the
young objects of the streaming callbacks, never the whole of rclpy/numpy.
"""
from __future__ import annotations

import gc
import os

PRIORITY_HELP = ('SCHED_FIFO priority of the node\'s threads (1-99; 0 = ordinary '
                 'scheduling); falls back to ordinary scheduling where not permitted')


def set_fifo(priority: int, logger=None, all_threads=False, exclude=()) -> bool:
    """SCHED_FIFO at ``priority`` for the calling thread; False (and a note) if refused.

    ``all_threads``: every thread of the process as it is now, the middleware's
    receive threads included (Fast DDS starts them in ``rclpy.init``/node creation;
    a message waits for one of them before the executor sees it), less the thread
    ids in ``exclude`` (threads that set their own policy).
    """
    if priority <= 0 or not hasattr(os, 'sched_setscheduler'):
        return False
    tids = [0]
    if all_threads:
        try:
            tids = [int(t) for t in os.listdir('/proc/self/task') if int(t) not in exclude]
        except OSError:
            pass
    param = os.sched_param(int(priority))
    try:
        for tid in tids:
            try:
                os.sched_setscheduler(tid, os.SCHED_FIFO, param)
            except ProcessLookupError:   # a thread that ended meanwhile
                pass
    except (PermissionError, OSError) as exc:
        if logger is not None:
            logger.info(f'real-time scheduling not available ({exc}); '
                        'running with ordinary scheduling')
        return False
    return True


def set_ordinary():
    """Back to ordinary scheduling for the calling thread (a busy loop must not hold a CPU)."""
    try:
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
    except (AttributeError, OSError):
        pass
    return False


def quiet_gc():
    """Freeze what start-up left alive: later collections scan the young objects only."""
    gc.collect()
    gc.freeze()


def realtime_node(node, exclude=()):
    """Before spinning a streaming node: all its threads (less ``exclude``) at its
    ``thread_priority``, and the start-up objects frozen out of the collector."""
    set_fifo(node.get_parameter('thread_priority').value, node.get_logger(),
             all_threads=True, exclude=exclude)
    quiet_gc()
