"""The planner service on messages: persistence decides what it avoids."""

import subprocess
import sys

from helpers import RecordingBus
from sonarnav.schemas import messages as m
from sonarnav.services.planner.service import Planner, PlannerServiceParams
from sonarnav.services.tracking.core import TrackerParams


def obstacle(x, y):
    return m.Obstacle(shape="circle", center_m=(x, y), semi_axes_m=(0.5, 0.5), protection_semi_axes_m=(2.5, 2.5))


def planner(persist_hits, persist_of, one_ping_within_m=5.0):
    bus = RecordingBus()
    p = Planner(PlannerServiceParams(tracking=TrackerParams(persist_hits=persist_hits, persist_of=persist_of),
                                     one_ping_within_m=one_ping_within_m), bus)
    mission = m.Mission(mission_id="t", start_m=(0.0, 0.0), goal_m=(0.0, 25.0), replan_period_s=0.0)
    p.on_message("mission/current", mission, 0.0)
    return p, bus


def plan(p, bus, k, obstacles):
    t = 0.1 * k
    p.on_message("nav/pose", m.PoseEstimate(stamp_s=t, x_m=0.0, y_m=0.0, heading_rad=0.0, source="gps"), t)
    p.on_message("perception/obstacles", m.Obstacles(stamp_s=t, ping_number=k, obstacles=obstacles), t)
    path = [msg for s, msg in bus.sent if s == "planning/path"][-1]
    return path.clearance_m  # to the nearest zone it planned with; -1: none


def test_a_far_detection_is_avoided_once_persistent_a_near_one_at_once():
    p, bus = planner(3, 5)
    far = [obstacle(0.0, 12.0)]
    assert plan(p, bus, 0, []) == -1.0  # the first ping avoids all it sees (test_tracking); it saw nothing
    assert [plan(p, bus, k, far) for k in range(1, 4)][:2] == [-1.0, -1.0]  # a fish would be gone by now
    assert plan(p, bus, 4, far) > 0 and p.counts["unconfirmed"] == 2
    p, bus = planner(3, 5)
    assert plan(p, bus, 0, far) > 0  # what the first ping sees, it avoids at once
    p, bus = planner(3, 5)
    assert plan(p, bus, 0, [obstacle(0.5, 4.0)]) > 0  # within 5 m: no time to wait
    p, bus = planner(1, 1)  # persistence off: every detection is avoided from its first ping
    assert plan(p, bus, 0, far) > 0 and p.counts["unconfirmed"] == 0



def test_the_compiled_code_is_loaded_before_the_first_ping():
    """In a fresh process (this one's tests may have loaded it already)."""
    probe = ("from sonarnav.services.planner import astar, sides; "
             "from sonarnav.services.planner.service import Planner, PlannerServiceParams; "
             "Planner(PlannerServiceParams(), None); "
             "print(*[k.py_func.__name__ for k in (astar._astar_8, astar._smooth, sides._passing_sides) "
             "if not k.signatures])")
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=120, check=True)
    assert out.stdout.split() == [], f"compiled or loaded on the first ping: {out.stdout}"
