"""What a process does on SIGTERM: its stop flag is set, and if it is still running 1.5 s
later (it has 2 s before SIGKILL) every thread's stack goes to stderr, to be read in its log."""

import signal
import subprocess
import sys
import textwrap
import time

CHILD = textwrap.dedent("""
    import sys, time
    from sonarnav.services.shell.runtime import StopFlag
    stop = StopFlag()
    stop.install_signal_handlers()
    print("ready", flush=True)
    stop.event.wait(30)
    def held_up_after_the_stop():
        time.sleep(float(sys.argv[1]))
    held_up_after_the_stop()
""")


def _stopped(hold_s: float) -> tuple[int, str]:
    p = subprocess.Popen([sys.executable, "-c", CHILD, str(hold_s)], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                         text=True)
    try:
        assert p.stdout.readline() == "ready\n"
        p.send_signal(signal.SIGTERM)
        time.sleep(2.0)  # the time a service has before its SIGKILL
        if p.poll() is None:
            p.kill()
        _, err = p.communicate(timeout=10)
        return p.returncode, err
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()


def test_a_process_held_up_after_sigterm_writes_where_it_is():
    code, err = _stopped(hold_s=30.0)
    assert code == -signal.SIGKILL
    assert "held_up_after_the_stop" in err and "Thread" in err


def test_a_process_that_stops_in_time_writes_nothing():
    code, err = _stopped(hold_s=0.2)
    assert code == 0 and err == ""
