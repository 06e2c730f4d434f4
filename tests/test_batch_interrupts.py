"""The batch's interrupt guard (pipeline.batch.runner._Interrupts): where a Ctrl-C or SIGTERM may stop the run.

With workers, the main thread spends its time inside the executor's locks (``submit``, ``wait``); an exception
raised there by a signal handler can leave a lock held, and the pool's shutdown then waits on it for ever (seen
once: a 2-worker batch that did not exit within 60 s of SIGINT). So with workers the interrupt is held until the
dispatch loop's next check; with the serial executor (clips run in this thread) it stops the clip at once. In
both, a clip being recorded is never cut half-way.
"""

from __future__ import annotations

import signal

import pytest

from pipeline.batch.runner import _Interrupts


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_with_workers_the_interrupt_waits_for_the_loop_check(sig):
    with _Interrupts(immediate=False) as guard:
        signal.raise_signal(sig)  # handled at once, in this thread: nothing raised here
        reached = True
        with pytest.raises(KeyboardInterrupt):
            guard.check()
        guard.check()  # raised once only
    assert reached


def test_serial_interrupt_stops_at_once():
    with _Interrupts(immediate=True), pytest.raises(KeyboardInterrupt):
        signal.raise_signal(signal.SIGINT)
        pytest.fail("the interrupt should have stopped the clip")


@pytest.mark.parametrize("immediate", [True, False])
def test_a_clip_being_recorded_is_not_cut(immediate):
    steps = []
    with _Interrupts(immediate=immediate) as guard:
        with pytest.raises(KeyboardInterrupt):
            with guard.critical():
                signal.raise_signal(signal.SIGINT)
                steps.append("recorded")  # still runs: the interrupt is held
            guard.check()
    assert steps == ["recorded"]


def test_the_previous_handlers_come_back():
    before = signal.getsignal(signal.SIGINT)
    with _Interrupts(immediate=False):
        assert signal.getsignal(signal.SIGINT) is not before
    assert signal.getsignal(signal.SIGINT) is before
