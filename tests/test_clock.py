"""The simulated clock wakes a service's main loop at its next tick, not on every clock."""

import math

from sonarnav.schemas import messages as m
from sonarnav.services.shell.runtime import SimClockSource


def clocks(source, stamps):
    return [source.update(m.SimClock(stamp_s=s)) for s in stamps]


def test_every_clock_wakes_the_loop_until_it_says_when():
    source = SimClockSource()
    assert clocks(source, [0.02, 0.04]) == [True, True] and source.now == 0.04


def test_a_ticking_service_is_woken_at_its_tick_and_after():
    source = SimClockSource()
    source.wake_at = 0.10  # its next tick
    assert clocks(source, [0.04, 0.08, 0.10, 0.12]) == [False, False, True, True]
    assert source.now == 0.12  # the time is taken whether or not it wakes the loop


def test_a_service_without_a_tick_is_woken_by_its_messages_only():
    source = SimClockSource()
    source.wake_at = math.inf
    assert clocks(source, [0.02, 1e6]) == [False, False] and source.now == 1e6
