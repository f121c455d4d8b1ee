"""kneeforce.run.fork.both: the second computation in a forked child, the same results as
computed here, and the child a helper only (its failures computed here, it ends with the
parent's interrupt)."""
import os

import pytest

from kneeforce.run import fork

needs_fork = pytest.mark.skipif(not fork.can_fork(), reason="needs a forking platform and two processors")


@needs_fork
def test_the_second_runs_in_a_child_and_comes_back_whole():
    here = os.getpid()
    a, b = fork.both(lambda: ("first", os.getpid()), lambda: ("second", os.getpid(), list(range(100000))))
    assert a == ("first", here)
    assert b[0] == "second" and b[1] != here and b[2] == list(range(100000))


def test_without_parallel_both_run_here_in_order():
    calls = []
    a, b = fork.both(lambda: calls.append("first") or 1, lambda: calls.append("second") or 2, parallel=False)
    assert (a, b) == (1, 2) and calls == ["first", "second"]


@needs_fork
def test_a_child_that_dies_is_computed_here():
    here = os.getpid()

    def second():
        if os.getpid() != here:
            os.kill(os.getpid(), 9)       # the child is killed before it sends anything
        return "computed here"
    assert fork.both(lambda: "first", second) == ("first", "computed here")


@needs_fork
def test_an_error_in_the_second_is_raised_here():
    def second():
        raise ValueError("bad frame")
    with pytest.raises(ValueError, match="bad frame"):
        fork.both(lambda: "first", second)


@needs_fork
def test_an_interrupt_of_the_first_ends_the_child():
    started, never = os.pipe(), os.pipe()

    def second():
        os.write(started[1], str(os.getpid()).encode() + b"\n")
        os.read(never[0], 1)              # blocks: nothing is ever written
        return "too late"
    pid = []

    def first():
        pid.append(int(os.read(started[0], 64).decode()))    # the child is running
        raise KeyboardInterrupt
    try:
        with pytest.raises(KeyboardInterrupt):
            fork.both(first, second)
    finally:
        for fd in (*started, *never):
            os.close(fd)
    with pytest.raises(ProcessLookupError):
        os.kill(pid[0], 0)                # gone, and reaped
