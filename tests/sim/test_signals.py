"""sim.signals.StopSignals: the first SIGINT/SIGTERM is a stop request; a second one interrupts or is ignored."""

from __future__ import annotations

import os
import signal
import threading

import pytest

from sim.signals import StopSignals


class _FakeLoop:
    stop_requested = False


@pytest.mark.parametrize("sig,code", [(signal.SIGTERM, 143), (signal.SIGINT, 130)])
def test_stop_signals_remembered_before_the_loop_exists(sig, code):
    before = signal.getsignal(sig)
    loop = _FakeLoop()
    with StopSignals(second_interrupts=True) as stop:
        os.kill(os.getpid(), sig)  # arrives "during construction": there is no loop yet
        assert stop.signum == sig and not loop.stop_requested
        stop.attach(loop)
        assert loop.stop_requested and stop.exit_code == code
        with pytest.raises(KeyboardInterrupt):
            os.kill(os.getpid(), sig)  # a second signal interrupts at once
    assert signal.getsignal(sig) is before


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_a_sweep_ignores_the_second_signal(sig):
    before = signal.getsignal(sig)
    loop = _FakeLoop()
    with StopSignals(second_interrupts=False) as stop:
        stop.attach(loop)
        os.kill(os.getpid(), sig)
        assert stop.requested and stop.name == sig.name and loop.stop_requested
        os.kill(os.getpid(), signal.SIGINT if sig == signal.SIGTERM else signal.SIGTERM)  # nothing is raised
        os.kill(os.getpid(), sig)
        assert stop.signum == sig and stop.exit_code == 128 + sig  # the first signal is the one reported
    assert signal.getsignal(sig) is before


@pytest.mark.parametrize("second_interrupts", [False, True])
def test_the_first_signal_interrupts_a_run_marked_interruptible(second_interrupts):
    with StopSignals(second_interrupts=second_interrupts) as stop:
        stop.interruptible = True  # a run executing in this process, as the sweep's inline runs do
        with pytest.raises(KeyboardInterrupt):
            os.kill(os.getpid(), signal.SIGTERM)
        assert stop.signum == signal.SIGTERM and not stop.interruptible


def test_no_signal_means_no_request_and_ctrl_c_as_the_default_code():
    with StopSignals(second_interrupts=False) as stop:
        assert not stop.requested and stop.name == "" and stop.exit_code == 130


def test_disarm_gives_ctrl_c_back():
    # the handler in place before (a background job inherits SIGINT ignored: start from Python's own)
    inherited = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        with StopSignals(second_interrupts=True) as stop:
            assert signal.getsignal(signal.SIGINT) == stop._handle
            stop.disarm()
            assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
            with pytest.raises(KeyboardInterrupt):
                os.kill(os.getpid(), signal.SIGINT)  # the default handler raises again
        assert stop.signum is None
    finally:
        signal.signal(signal.SIGINT, inherited)


def test_off_the_main_thread_no_handler_is_installed():
    before, seen = signal.getsignal(signal.SIGTERM), {}

    def enter():
        with StopSignals(second_interrupts=False):
            seen["handler"] = signal.getsignal(signal.SIGTERM)

    thread = threading.Thread(target=enter)
    thread.start()
    thread.join()
    assert seen["handler"] is before
