"""The simulated sonar service: its model is ready before the first ping, and getting it
ready draws nothing from the pings' own random generator."""

import numpy as np

from helpers import RecordingBus
from sonarnav.schemas import messages as m
from sonarnav.services.sonar import core
from sonarnav.services.sonar.service import Sonar, SonarServiceParams


def test_the_model_is_ready_before_the_first_ping_and_the_pings_are_unchanged():
    sonar = core.SonarParams(model="realistic", water_depth_m=2.5, tilt_deg=3.0, speckle_looks=3.0)
    core.speckle_quantiles.cache_clear()
    service = Sonar(SonarServiceParams(sonar=sonar, seed=7), RecordingBus())
    assert core.speckle_quantiles.cache_info().currsize == 1  # the speckle's table, built at start-up

    truth = m.Truth(stamp_s=1.0, x_m=0.0, y_m=0.0, heading_rad=0.0, surge_m_s=0.0, yaw_rate_rad_s=0.0,
                    vehicle_radius_m=0.5, obstacles=[m.TruthObstacle(x_m=1.0, y_m=8.0, radius_m=0.5)])
    service.on_message("sim/truth", truth, 1.0)
    service.iterate(1.0)
    (suffix, ping), = service.bus.sent
    expected = core.render_ping(sonar, np.zeros(2), 0.0, [(1.0, 8.0, 0.5)], np.random.default_rng(7))
    assert suffix == "sensors/sonar/ping"
    assert np.array_equal(ping.intensities, expected)  # the first ping is the seed's first, as before
