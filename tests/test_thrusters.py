"""The thruster drivers' pure parts and the actuator's fail-safe around a driver: pulse
widths for ESCs, the Maestro's compact protocol, MAVLink's speed and yaw-rate targets."""

import pytest

from helpers import RecordingBus
from sonarnav.schemas import messages as m
from sonarnav.services.actuator import maestro
from sonarnav.services.actuator.core import NEUTRAL, PwmParams, command_to_pulse_us, pulse_to_command
from sonarnav.services.actuator.drivers import ThrusterDriver
from sonarnav.services.actuator.mavlink import MavlinkParams, targets_for
from sonarnav.services.actuator.service import Actuator, ActuatorServiceParams

PWM = PwmParams()


@pytest.mark.parametrize("command, pulse", [(127, 1500.0), (128, 1500.0), (255, 1900.0), (0, 1100.0),
                                            (191, 1500.0 + 400 * 63 / 127)])
def test_pulse_widths(command, pulse):
    assert command_to_pulse_us(command, PWM) == pytest.approx(pulse)


def test_reversal_mirrors_about_neutral_and_the_dead_band_holds_neutral():
    assert command_to_pulse_us(255, PWM, reverse=True) == 1100.0
    assert command_to_pulse_us(0, PWM, reverse=True) == 1900.0
    banded = PwmParams(dead_band=3)
    assert [command_to_pulse_us(c, banded) for c in (124, 125, 130, 131, 132)] == \
        [1500.0, 1500.0, 1500.0, 1500.0, pytest.approx(1500 + 400 * 4 / 127)]


@pytest.mark.parametrize("reverse", [False, True])
def test_every_command_survives_the_wire(reverse):
    """command -> pulse -> the Maestro's quarter-microseconds -> the ESC's reading."""
    for c in range(256):
        frame = maestro.set_target(3, command_to_pulse_us(c, PWM, reverse))
        (ch, q), = maestro.decode_commands(frame)[0]
        back = pulse_to_command(q / 4, PWM, reverse)
        assert ch == 3 and back == (NEUTRAL if c in (127, 128) else c), c


def test_set_target_bytes_follow_the_manual():
    # Pololu's example: 1500 us on channel 2 is 0x84, 0x02, 0x70, 0x2E
    assert maestro.set_target(2, 1500.0) == bytes([0x84, 0x02, 0x70, 0x2E])
    with pytest.raises(ValueError):
        maestro.set_target(24, 1500.0)


def test_the_simulated_maestro_skips_what_is_not_a_command():
    data = b"\xff\x00" + maestro.set_target(0, 1600) + bytes([0x84, 0x80, 0, 0]) + bytes([maestro.GET_ERRORS]) \
        + maestro.set_target(1, 1400)[:2]
    targets, errors, tail = maestro.decode_commands(data)
    assert targets == [(0, 6400)] and errors == 1 and tail == maestro.set_target(1, 1400)[:2]


@pytest.mark.parametrize("left, right, speed, yaw_rate", [
    (128, 128, 0.0, 0.0),
    (127, 128, 0.0, 0.0),
    (179, 159, 0.22, 0.05),  # SurgeRef 22, HeadRef 10 (eq. 13-14), truncation aside
    (37, 218, 0.0, -0.5),  # HeadRef -100: a turn to port on the spot at 0.5 rad/s
])
def test_mavlink_targets_invert_the_thrust_mapping(left, right, speed, yaw_rate):
    s, r = targets_for(left, right, MavlinkParams())
    assert s == pytest.approx(speed, abs=0.012) and r == pytest.approx(yaw_rate, abs=0.03)


def test_mavlink_speed_is_limited():
    assert targets_for(255, 255, MavlinkParams(max_speed_m_s=0.5))[0] == 0.5


class FlakyDriver(ThrusterDriver):
    """Fails once on a driving command, as a driver whose device misbehaves."""

    def __init__(self):
        self.sent, self.failed = [], False

    def send(self, left, right, now):
        if (left, right) != (NEUTRAL, NEUTRAL) and not self.failed:
            self.failed = True
            raise OSError("EIO")
        self.sent.append((left, right))
        return True


class NotReadyDriver(ThrusterDriver):
    sent = 0

    @property
    def not_ready(self):
        return "disarmed"

    def send(self, left, right, now):
        self.sent += (left, right) != (NEUTRAL, NEUTRAL)
        return False


def drive(driver):
    bus = RecordingBus()
    a = Actuator(ActuatorServiceParams(), bus)
    a.driver = driver
    a.on_message("control/guidance", m.GuidanceCommand(stamp_s=1.0, surge_ref=22, head_ref=10, state="tracking"),
                 1.0)
    return a, bus


def test_a_failing_driver_is_told_neutral_next_and_the_actuator_carries_on():
    a, bus = drive(FlakyDriver())
    assert a.driver.sent == [(NEUTRAL, NEUTRAL)]  # right after the failure
    assert bus.sent[-1][1].neutral_reason == "driver_failed" and a.driver_errors == 1
    a.iterate(1.05)
    assert a.driver.sent[-1] == (179, 159) and bus.sent[-1][1].left == 179  # the next command goes through


def test_a_driver_that_is_not_ready_gets_neutral_and_says_why():
    a, bus = drive(NotReadyDriver())
    assert a.driver.sent == 0
    t = bus.sent[-1][1]
    assert (t.left, t.right, t.neutral_reason) == (NEUTRAL, NEUTRAL, "driver_disarmed")
