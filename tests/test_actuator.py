"""Thrust mapping, eq. (13)-(14), and the actuator's failsafe."""

import pytest

from sonarnav.services.actuator.core import ActuatorParams, actuate, thrust_mapping, thrust_to_drive


def test_paper_worked_example():
    # §6.3: SurgeRef = -45, HeadRef = +55 -> 156 (156.62) left, 37 (37.49) right: a right turn.
    assert thrust_mapping(-45, 55) == (156, 37)


@pytest.mark.parametrize("surge, head, left, right", [
    (0, 0, 128, 128),
    (100, 0, 218, 218),  # 12.8 * sqrt(50) + 128 = 218.5
    (100, 100, 255, 128),  # 12.8 * 10 + 128 = 256, limited to 255
    (-100, -100, 0, 128),
    (0, 100, 218, 37),
    (22, 0, 170, 170),  # the paper's cruise: 12.8 * sqrt(11) + 128 = 170.45
    (22, 10, 179, 159),
])
def test_mapping_table(surge, head, left, right):
    assert thrust_mapping(surge, head) == (left, right)


def test_positive_headref_turns_to_starboard():
    left, right = thrust_mapping(22, 40)
    assert left > right


def test_drive_inverts_the_mapping_up_to_truncation():
    for s in range(-100, 101, 7):
        for h in range(-100, 101, 9):
            left, right = thrust_mapping(s, h)
            if 0 < left < 255 and 0 < right < 255:
                assert thrust_to_drive(left) + thrust_to_drive(right) == pytest.approx(s, abs=3.5)
    assert thrust_to_drive(127) == thrust_to_drive(128) == 0.0


def test_failsafe_neutral_when_stale_or_absent():
    p = ActuatorParams(command_timeout_s=0.5)
    assert actuate(10.0, None, 22, 0, p) == (128, 128, "no_command")
    assert actuate(10.0, 9.6, 22, 0, p)[2] == ""
    assert actuate(10.0, 9.4, 22, 0, p) == (128, 128, "stale")
    assert actuate(10.0, 9.9, 0, 0, p) == (128, 128, "stopped")
