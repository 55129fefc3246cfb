"""sim.process_exit.exit_text: the words the tracker process and the sweep's workers use for a child's exit."""

from __future__ import annotations

import signal

from sim.process_exit import exit_text


def test_exit_codes_in_words():
    assert exit_text(None) == "still running"
    assert exit_text(0) == "exit code 0" and exit_text(3) == "exit code 3"
    assert exit_text(-signal.SIGKILL) == "killed by SIGKILL"
    assert exit_text(-200) == "killed by signal 200"  # not a signal this platform names


def test_a_handled_stop_signal_is_named_only_where_asked():
    stopped_by = {signal.SIGTERM, signal.SIGINT, signal.SIGHUP}
    assert exit_text(128 + signal.SIGTERM) == "exit code 143"  # the tracker process names no handled signal
    assert exit_text(128 + signal.SIGTERM, stopped_by) == "ended by SIGTERM"
    assert exit_text(128 + signal.SIGKILL, stopped_by) == "exit code 137"
