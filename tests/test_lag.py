"""How far a service lags its inputs: measured by the runtime, judged by the launcher."""

from sonarnav.schemas import messages as m
from sonarnav.services.shell.runtime import InputAges, TickSchedule
from sonarnav.tools.running import sim

# the least of a run's result that its summary reads: an uneventful arrival
ARRIVED = {"scenario": "s", "outcome": "arrived", "reached_goal": True, "final_position_m": [0, 0],
           "final_position_error_m": 0.1, "time_to_goal_s": 1.0, "min_inoffensive_distance_m": 1.0, "collided": False,
           "replans": 1, "no_path_replans": 0, "first_no_path_s": None, "max_abs_heading_deg": 1.0, "sim_time_s": 1.0,
           "wall_time_s": 1.0}


def test_input_ages_are_the_clock_less_the_stamp_of_what_is_acted_on():
    ages = InputAges()
    ages.add("sensors/sonar/ping", m.Heading(stamp_s=10.0, heading_rad=0.0), 10.3)
    ages.add("nav/pose", m.Heading(stamp_s=10.2, heading_rad=0.0), 10.3)
    ages.add("mission/current", m.Mission(mission_id="x", start_m=(0, 0), goal_m=(0, 1)), 10.3)  # no stamp
    ages.add("sim/truth", m.Heading(stamp_s=12.0, heading_rad=0.0), 1.8e9)  # another clock's stamp
    ages.add("nav/pose", m.Heading(stamp_s=11.0, heading_rad=0.0), 10.9)  # from the future: not negative
    assert ages.take_window() == 0.3
    assert ages.take_window() == -1.0  # nothing since the last status
    ages.add("nav/pose", m.Heading(stamp_s=11.0, heading_rad=0.0), 11.1)
    assert ages.take_window() == 0.1 and round(ages.max_s, 6) == 0.3


def test_a_tick_runs_once_due_and_its_lateness_and_the_ticks_passed_over_are_counted():
    ticks, period = TickSchedule(), 0.1
    ran = [t for t in (0.0, 0.04, 0.08, 0.12, 0.16, 0.2, 0.24) if ticks.due(t, period)]
    assert ran == [0.0, 0.12, 0.2] and ticks.take_window() == 0.02  # the second was 0.02 s late
    assert ticks.due(0.45, period) and ticks.due(0.46, period)  # late: it catches up, tick by tick
    assert not ticks.due(0.48, period) and ticks.skipped == 0 and ticks.take_window() == 0.15
    # a clock at 1.5 s: the tick due at 0.5 s is 10 periods late; start afresh, 0.5-1.4 s passed over
    assert ticks.due(1.5, period) and ticks.skipped == 10 and ticks.take_window() == 1.0
    assert ticks.next_s == 1.6 and round(ticks.max_s, 6) == 1.0
    assert ticks.due(0.2, period) and ticks.skipped == 10  # the clock jumped back: afresh, nothing skipped
    assert ticks.take_window() == 0.0 and ticks.take_window() == -1.0


def test_a_service_whose_ticks_run_late_has_fallen_behind_though_its_inputs_are_fresh():
    ev = sim.Evaluation(vehicle_radius_m=0.5)
    for k in range(3):  # the sonar: the latest truth is fresh, its pings are 0.7-0.9 s late
        ev.on_status(m.Status(service="sonar", stamp_s=10.0 + k, state="running", input_age_s=0.04,
                              max_input_age_s=0.08, tick_late_s=(0.7, 0.8, 0.9)[k], max_tick_late_s=(0.7, 0.8, 0.9)[k],
                              ticks_skipped=12 * k))
    r = sim.lag_summary(ev.statuses, ev.behind_s, ev.behind_from_s)
    assert r["fell_behind"] == {"sonar": 0.9} and r["fell_behind_from_s"] == {"sonar": 11.0}
    assert r["skipped_ticks"] == {"sonar": 24} and r["max_tick_late_s"] == {"sonar": 0.9}
    text = sim.summary_text({**ARRIVED, **r})
    assert "FELL BEHIND            sonar: sonar ticked up to 0.90 s late (simulated), first at t = 11.0 s" in text
    assert "SKIPPED TICKS          sonar 24 (" in text


def status(name, age, max_age=None, stamp_s=1.0):
    return m.Status(service=name, stamp_s=stamp_s, state="running", input_age_s=age,
                    max_input_age_s=age if max_age is None else max_age)


def test_behind_means_two_statuses_in_a_row_over_the_limit():
    ev = sim.Evaluation(vehicle_radius_m=0.5)
    ev.on_status(status("segmentation", 1.2))  # one hiccup (the first ping, every process starting)
    ev.on_status(status("segmentation", 0.05, 1.2))
    ev.on_status(status("planner", 0.9, stamp_s=3.0))
    ev.on_status(status("planner", 2.1, stamp_s=4.0))
    ev.on_status(status("planner", 0.7, 2.1, stamp_s=5.0))
    r = sim.lag_summary(ev.statuses, ev.behind_s, ev.behind_from_s)
    assert r["fell_behind"] == {"planner": 2.1} and r["fell_behind_from_s"] == {"planner": 4.0}
    assert r["max_input_age_s"] == {"planner": 2.1, "segmentation": 1.2}
    text = sim.summary_text({**ARRIVED, **r})
    assert "FELL BEHIND            planner: planner acted on inputs up to 2.10 s old (simulated), first at t = 4.0 s" \
        in text


def test_a_queue_puts_back_what_a_pass_did_not_reach_in_order_and_within_capacity():
    from sonarnav.services.shell.runtime import Mailbox

    box = Mailbox(keep_all=True, capacity=3)
    for i in range(3):
        box.put("sensors/sonar/ping", i)
    mail = box.drain()
    box.put("sensors/sonar/ping", 3)  # arrived while the pass worked
    box.requeue(mail[1:])  # the pass ran out of time after the first
    assert box.pending() == 3 and [msg for _, msg in box.drain()] == [1, 2, 3]
    box.put("nav/pose", 4)
    box.requeue([("sensors/sonar/ping", 1), ("sensors/sonar/ping", 2), ("sensors/sonar/ping", 3)])
    assert [msg for _, msg in box.drain()] == [2, 3, 4]  # full: the oldest goes, and is counted
    assert box.overwritten == {"sensors/sonar/ping": 1}


def test_an_observer_is_not_woken_by_each_message():
    """The monitor takes its mail at each pass of its loop (at least every LOOP_WAIT_S), not a
    wake for each of some 5 000 messages a wall second at --speed 10."""
    from sonarnav.services.monitor.service import Monitor
    from sonarnav.services.shell.runtime import Mailbox, Service

    assert not Monitor.wakes_on_message and Service.wakes_on_message
    quiet, woken = Mailbox(keep_all=True, wake_on_put=False), Mailbox(keep_all=True)
    for box in (quiet, woken):
        box.put("sim/truth", 1)
        box.put("sim/truth", 2)
    assert not quiet.wake.is_set() and woken.wake.is_set()
    assert [msg for _, msg in quiet.drain()] == [1, 2]
    quiet.reject("sim/truth", "bad")  # what is wrong still wakes it
    assert quiet.wake.is_set()


def test_the_recording_catches_up_before_the_monitor_is_stopped(tmp_path):
    """At a high --speed the monitor falls behind: the launcher stops the other services, waits
    until the monitor reports nothing queued, and says what the recording lacks."""
    import subprocess
    import sys
    import threading
    import time

    launcher = sim.Launcher(tmp_path)
    for name in ("planner", "monitor"):  # real processes, stopped by real signals
        launcher.logs[name] = open(tmp_path / f"{name}.log", "ab")
        launcher.procs[name] = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    ev, lock = sim.Evaluation(vehicle_radius_m=0.5), threading.Lock()

    def monitor_status(queued):
        st = m.Status(service="monitor", stamp_s=1.0, state="running", overwritten={"sim/truth": 7},
                      detail={"queued": float(queued)})
        with lock:
            ev.on_status(st)

    monitor_status(0)  # sent before the others stopped: what they sent last is not in it
    said = []
    threading.Timer(0.3, monitor_status, (900,)).start()
    threading.Timer(0.6, monitor_status, (0,)).start()
    t0 = time.monotonic()
    try:
        lacks = sim._let_the_recording_catch_up(launcher, ev, lock, said.append)
        assert 0.5 < time.monotonic() - t0 < 5.0
        assert lacks == {"recording_dropped_messages": 7, "recording_unwritten_messages": 0}
        assert launcher.procs["planner"].poll() is not None and launcher.procs["monitor"].poll() is None
        assert said == ["  the recording is 900 messages behind the run: waiting for the monitor to write them"]
    finally:
        report = launcher.stop_all()
    assert set(report) == {"planner", "monitor"} and all(r["clean"] for r in report.values())
    text = sim.summary_text({**ARRIVED, **lacks})
    assert "RECORDING INCOMPLETE   the monitor fell behind and did not record 7 messages (7 dropped" in text


def test_the_cores_each_service_kept_busy_leave_out_its_start_up(monkeypatch):
    """CPU seconds per wall second from a service's first status under way (stamp > 0) to its
    last; the launcher's summary names the busiest."""
    wall = iter([100.0, 101.0, 103.0, 100.5, 102.5])
    monkeypatch.setattr(sim.time, "monotonic", lambda: next(wall))
    ev = sim.Evaluation(vehicle_radius_m=0.5)

    def st(name, stamp_s, cpu_s):
        return m.Status(service=name, stamp_s=stamp_s, state="running", detail={"cpu_s": cpu_s})

    ev.on_status(st("planner", 0.0, 3.0))  # start-up, before the clock runs: not counted (no wall time drawn)
    for name, stamp, cpu in (("planner", 1.0, 3.5), ("planner", 2.0, 3.8), ("planner", 4.0, 4.5),
                             ("monitor", 1.0, 1.0), ("monitor", 5.0, 2.0)):
        ev.on_status(st(name, stamp, cpu))
    cores = sim.cpu_cores(ev.first_cpu, ev.last_cpu)
    assert cores == {"monitor": 0.5, "planner": 0.333}
    text = sim.summary_text({**ARRIVED, "cpu_cores": cores})
    assert "cores                  0.83 for the services: monitor 0.50, planner 0.33" in text
