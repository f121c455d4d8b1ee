"""Two independent computations on two processors: one in a forked child process, one here.

``kneeforce analyze`` reads a motion twice (inverse dynamics, quasi-static), each reading a
static optimization of every frame and independent of the other: on two processors the second
is computed by a child process forked when the first starts.  Everything the child needs is
already in memory (fork copies it: the CasADi functions need no rebuild), and it sends its
result back pickled.  The child is only a helper: where the platform cannot fork (Windows;
macOS, where forking a process that has loaded system frameworks is unsafe), the machine has
one processor, or the child fails in any way (killed, an exception, a result that does not
pickle), the second computation is done here, after the first, as it would be without it, so
results and errors are the same either way.  The child computes and writes nothing; it leaves
the signals to the parent (SIGINT and SIGTERM end it without a word, and it ends when the
parent does), so an interrupt is handled by the command line alone (kneeforce.cli.main).
"""
from __future__ import annotations

import multiprocessing
import os
import pickle
import signal
import sys
from typing import Callable

#: Linux's prctl option that sends the child a signal when its parent ends
_PR_SET_PDEATHSIG = 1


def can_fork() -> bool:
    """Whether :func:`both` computes in a child: a platform that forks safely (Linux and the
    other POSIX systems but macOS) and more than one processor for this process."""
    if sys.platform in ("win32", "darwin") or "fork" not in multiprocessing.get_all_start_methods():
        return False
    try:
        cpus = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        cpus = os.cpu_count() or 1
    return cpus > 1


def _end_with_parent() -> None:
    try:
        import ctypes
        ctypes.CDLL(None, use_errno=True).prctl(_PR_SET_PDEATHSIG, int(signal.SIGKILL))
    except (OSError, AttributeError):    # not Linux: the parent's kill on its way out ends it
        pass


def _child(compute: Callable, conn) -> None:
    """The child's whole life: signals to their defaults (no handler of the parent's, no wakeup
    file descriptor shared with its watchdog), compute, send, and leave without running the
    parent's exit handlers (os._exit)."""
    try:
        try:
            signal.set_wakeup_fd(-1)
        except ValueError:               # forked from another thread than the main one
            pass
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, signal.SIG_DFL)
        _end_with_parent()
        conn.send_bytes(pickle.dumps(("ok", compute()), protocol=pickle.HIGHEST_PROTOCOL))
    except BaseException:                # noqa: BLE001 - any failure: the parent computes it
        pass
    finally:
        os._exit(0)


def both(first: Callable, second: Callable, parallel: bool = True) -> tuple:
    """(first(), second()): ``second`` in a forked child while ``first`` runs here, where
    ``parallel`` and :func:`can_fork`; else, or if the child fails, here after ``first``."""
    if not (parallel and can_fork()):
        return first(), second()
    ctx = multiprocessing.get_context("fork")
    receive, send = ctx.Pipe(duplex=False)
    child = ctx.Process(target=_child, args=(second, send), daemon=True, name="kneeforce-second")
    child.start()
    send.close()
    try:
        a = first()
        try:
            status, b = pickle.loads(receive.recv_bytes())
        except (EOFError, OSError, pickle.UnpicklingError):     # the child died or sent nothing
            status, b = "lost", None
        child.join()
    except BaseException:
        child.kill()
        child.join()
        raise
    finally:
        receive.close()
    return (a, b) if status == "ok" else (a, second())
