"""Other vessels' AIS: the receiver's sentences (pyais on both ends), the adapter over UDP on
loopback, the tracker's reported tracks, and the planner giving way to a vessel that the
sonar cannot see in time."""

import math
import socket
import time

import numpy as np
import pytest
from pyais.encode import encode_dict

from helpers import RecordingBus
from sonarnav.schemas import messages as m
from sonarnav.services.instruments import nmea
from sonarnav.services.instruments.links import LinkParams
from sonarnav.services.plant.core import ObstacleSpec, SensorParams, VehicleParams, World
from sonarnav.services.plant.instruments import ais_sentences
from sonarnav.services.instruments.ais import AisAdapter, AisAssembler, AisParams
from sonarnav.services.tracking.core import Measurement, Report, Tracker, restore_tracker, tracker_record


def decode_all(data: bytes, assembler=None):
    assembler = assembler or AisAssembler()
    framer = nmea.Framer(nmea.Counters())
    return [assembler.sentence(s, 5.0) for s in framer.feed(data)]


def vdm(fields: dict, seq_id=None) -> bytes:
    return "".join(s + "\r\n" for s in encode_dict(fields, talker_id="AI", sentence_type="VDM",
                                                   seq_id=seq_id)).encode()


def test_the_simulated_receivers_reports_decode_with_the_vessels_size():
    out = decode_all(ais_sentences(235000001, 43.30012, 5.36021, 1.2, 271.4, 1.6, 1.6))
    assert out[:2] == [None, None]  # message 5 in two parts: a size, no position
    r = out[2]
    assert isinstance(r, m.AisReport) and r.mmsi == 235000001 and r.ais_class == "A"
    assert (r.latitude_deg, r.longitude_deg) == pytest.approx((43.30012, 5.36021), abs=2e-6)  # 1/10000 minute
    assert r.speed_m_s == pytest.approx(1.2, abs=0.03)  # 0.1 knot
    assert math.degrees(r.course_rad) % 360 == pytest.approx(271.4, abs=0.05)
    assert (r.length_m, r.beam_m) == (2.0, 2.0)  # whole metres from the bow, stern and sides


def test_class_b_positions_take_the_size_of_their_part_b_static_report():
    data = vdm({"type": 24, "mmsi": 227000002, "partno": 1, "to_bow": 4, "to_stern": 2, "to_port": 1,
                "to_starboard": 1}) + vdm({"type": 18, "mmsi": 227000002, "lat": 43.3, "lon": 5.36, "speed": 3.0,
                                           "course": 90.0, "heading": 511})
    r = decode_all(data)[-1]
    assert r.ais_class == "B" and (r.length_m, r.beam_m) == (6.0, 2.0)
    assert r.course_rad == pytest.approx(math.pi / 2) and r.speed_m_s == pytest.approx(3.0 * 1852 / 3600)


def test_what_is_not_a_usable_report_is_refused_by_reason():
    good = vdm({"type": 1, "mmsi": 235000003, "lat": 43.3, "lon": 5.36, "speed": 2.0, "course": 10.0})
    bad_checksum = good[:-4] + (b"00" if good[-4:-2] != b"00" else b"11") + b"\r\n"
    no_position = vdm({"type": 1, "mmsi": 235000003, "lat": 91.0, "lon": 181.0, "speed": 2.0, "course": 10.0})
    no_velocity = vdm({"type": 1, "mmsi": 235000003, "lat": 43.3, "lon": 5.36, "speed": 102.3, "course": 360.0})
    base_station = vdm({"type": 4, "mmsi": 2275000, "lat": 43.3, "lon": 5.36})
    second_part_alone = vdm({"type": 5, "mmsi": 235000003, "shipname": "X"}, seq_id=3).split(b"\r\n")[1] + b"\r\n"
    out = decode_all(bad_checksum + no_position + no_velocity + base_station + second_part_alone + b"!AIVDM,junk\r\n")
    assert [r.reason for r in out] == ["checksum", "no_position", "no_velocity", "ignored", "fragments", "malformed"]
    assert isinstance(decode_all(good)[0], m.AisReport)  # and the same sentence, whole, is taken


def test_the_adapter_reads_a_receiver_over_udp_on_loopback():
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    bus = RecordingBus()
    adapter = AisAdapter(AisParams(link=LinkParams(kind="udp", listen=f"127.0.0.1:{port}")), bus)
    try:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as tx:
            deadline = time.monotonic() + 10.0
            while not bus.sent and time.monotonic() < deadline:
                # garbage, then a vessel's size and position: what a receiver on the network sends
                tx.sendto(b"\x00\xffnoise" + ais_sentences(235000004, 43.3, 5.36, 0.8, 45.0, 3.0, 1.0),
                          ("127.0.0.1", port))
                time.sleep(0.05)
                adapter.poll(1.0)
        assert bus.sent, "no report from the adapter"
        suffix, r = bus.sent[0]
        assert suffix == "sensors/ais/report" and r.mmsi == 235000004 and r.length_m == 4.0
        d = adapter.detail()
        assert d["vessels"] == 1.0 and d["published_readings"] >= 1 and d["garbage_bytes"] >= 1 and d["link_up"] == 1.0
    finally:
        adapter.shutdown(0.0)


def report(t, x, y, vx=-1.0, vy=0.0, key=235000005):
    return Report(key, t, (x, y), (vx, vy), 2.0, 0.15, 0.8, 2.5)


def test_a_vessel_that_reports_itself_is_a_confirmed_persistent_moving_track_at_once():
    tr = Tracker()
    t = tr.report(report(0.0, 30.0, 17.0))
    assert t.mmsi == 235000005 and t.persistent and tr.moving(t, 0.05)
    assert t.semi_axes_m == (0.8, 0.8) and t.protection_semi_axes_m == (2.5, 2.5)
    # pings that miss it (it is out of range, or the sonar cannot see it) do not drop it
    for k in range(20):
        tr.update([], 0.1 * (k + 1), lambda xy: True)
    assert tr.tracks == [t] and t.position[0] == pytest.approx(28.0, abs=0.01)
    # the next report corrects it, and an old one is carried forward on its own velocity
    tr.report(report(2.0, 28.5, 17.0))
    assert t.position[0] == pytest.approx(28.25, abs=0.3)
    tr.report(report(1.0, 29.5, 17.0))
    assert t.stamp_s == 2.0 and t.position[0] == pytest.approx(28.4, abs=0.3)
    restored = Tracker()
    restore_tracker(tracker_record(tr), restored)
    assert restored.tracks[0].mmsi == 235000005


def test_a_slow_vessels_reported_velocity_counts_as_moving_where_a_sonar_tracks_would_not():
    """A report's velocity is the vessel's own measurement: moving at two of its sigmas, where
    a sonar track, its velocity differentiated from a sliding centroid, needs three."""
    tr = Tracker()
    t = tr.report(Report(235000166, 0.0, (0.2, 6.0), (0.0, 0.134), 1.5, 0.05, 0.7, 2.5))
    assert tr.moving(t, 0.05)  # 0.134 m/s at 2.7 sigmas
    (sonar,) = Tracker().update([Measurement((5.0, 6.0), (0.5, 0.5), (2.5, 2.5))], 0.0, lambda xy: True)
    sonar.x[2:], sonar.seen_velocity_P = [0.0, 0.134], np.eye(2) * 0.05 ** 2
    assert not sonar.is_moving(0.05)
    t.x[2:] = [0.0, 0.09]  # under two sigmas: not moving
    assert not tr.moving(t, 0.05)


def test_the_sonar_and_the_reports_of_one_vessel_make_one_track():
    tr = Tracker()
    rng = np.random.default_rng(3)
    for k in range(30):  # the sonar sees it first
        x = 10.0 - 1.0 * 0.1 * k
        tr.update([Measurement((x + rng.normal(0, 0.1), 17.0 + rng.normal(0, 0.1)), (0.6, 0.6), (2.5, 2.5))],
                  0.1 * k, lambda xy: True)
    (sonar,) = tr.tracks
    t = tr.report(report(3.0, 7.5, 16.5))  # its AIS antenna, half a metre off its centre
    assert t is sonar and t.mmsi == 235000005 and len(tr.tracks) == 1
    assert t.semi_axes_m == (0.8, 0.8)  # at least the size it reports
    assert np.hypot(*(t.position - [7.0, 17.0])) < 0.3  # the sonar's precision is kept


@pytest.mark.parametrize(("sonar_seen_s", "offset_m", "velocity", "dropped"), [
    (0.0, 0.8, (-1.0, 0.1), True),  # out of the sonar's sight for 8 s, beside the report: a twin
    (7.0, 0.8, (-1.0, 0.1), False),  # still seen by the sonar: it may be the vessel's better fix
    (0.0, 3.0, (-1.0, 0.1), False),  # 3 m off a vessel 0.8 m in radius: another object
    (0.0, 0.8, (0.0, 1.0), False),  # going another way: another vessel
])
def test_a_sonar_twin_of_a_reporting_vessel_goes_once_the_sonar_has_lost_it(sonar_seen_s, offset_m, velocity,
                                                                            dropped):
    """Monte Carlo run 254: an overtaken vessel's AIS reports and the sonar's detections made two
    tracks; the sonar's, out of view, coasted on 0.1 m/s of a sliding centroid's bias across the
    vessel's course and was 7.7 m off it 60 s on, avoided where nothing was."""
    tr = Tracker()
    (twin,) = tr.update([Measurement((20.0, 17.0 + offset_m), (0.6, 0.6), (2.5, 2.5))], 8.0, lambda xy: True)
    vessel = tr.report(report(0.0, 28.0, 17.0))  # its first report, 8 m off the sonar's: its own track
    assert vessel is not twin
    twin.x[2:], twin.P[2:, 2:], twin.proven, twin.sonar_seen_s = velocity, 0.05 ** 2 * np.eye(2), True, sonar_seen_s
    tr.report(report(8.0, 20.0, 17.0))  # the vessel, at -1 m/s, where its reports put it
    assert (twin not in tr.tracks) == dropped and vessel in tr.tracks
    assert len(tr.tracks) == (1 if dropped else 2)


def test_a_sonar_twin_coasting_off_the_vessel_on_a_biased_velocity_goes_once_lost():
    """Monte Carlo run 116 with the seabed's shadow test on: beside a head-on vessel's own
    track, a sonar track seen 14 times was proven to move, on a velocity half a metre a
    second across the vessel's course (its echo split and sliding); lost by the sonar beside
    the vessel, it coasted on that bias, out of the vessel's gate by its next report, and
    32 m off any object 60 s on. Last seen beside where the vessel was then, it goes once lost."""
    tr = Tracker()
    vessel = tr.report(report(0.0, 0.0, 45.0, vx=0.0, vy=-1.49))
    tr.update([Measurement((-2.3, 30.1), (0.6, 0.6), (2.5, 2.5))], 10.0, lambda xy: True)  # outside its gate
    (twin,) = [t for t in tr.tracks if t is not vessel]
    twin.x[2:], twin.P[2:, 2:], twin.proven = (-0.53, -1.34), 0.05 ** 2 * np.eye(2), True
    tr.update([], 12.0, lambda xy: False)  # unseen for 2 s: it may still be the vessel's better fix
    assert twin in tr.tracks
    tr.update([], 12.3, lambda xy: False)  # lost: it goes, before it drifts off the vessel
    assert twin not in tr.tracks and vessel in tr.tracks


def test_the_world_sends_each_vessels_reports_at_its_interval_with_its_gnss_noise():
    vessel = ObstacleSpec(x_m=30.0, y_m=17.0, radius_m=0.8, vx_m_s=-1.0, ais_mmsi=235000006, ais_interval_s=10.0,
                          ais_noise_m=1.0)
    pile = ObstacleSpec(x_m=0.0, y_m=10.0, radius_m=0.5)
    w = World(VehicleParams(), (vessel, pile), SensorParams())
    sent = []
    while w.t < 60.0:
        w.step(0.02)
        sent += [(w.t, x, y) for _, x, y, _, _ in w.ais_due()]
    times = np.array([t for t, _, _ in sent])
    assert len(sent) == 6 and np.allclose(np.diff(times), 10.0, atol=0.03)
    err = np.array([(x - (30.0 - t), y - 17.0) for t, x, y in sent])
    assert 0.2 < np.std(err) < 2.5
    with pytest.raises(ValueError, match="MMSI"):
        ObstacleSpec(x_m=0, y_m=0, radius_m=1, ais_mmsi=-1)


def crossing_run(ais: bool):
    from sonarnav.tools.running import inproc, scenario

    text = scenario.builtin_text("colregs-crossing-ais")
    if not ais:
        text = text.replace("ais_mmsi = 235000123", "")
    sc = scenario.parse(text, "colregs-crossing-ais")
    crossings, states, tracks = [], set(), []

    def truth(msg):  # where the vessel is when we cross its course (y = 17 m)
        if not crossings and msg.y_m >= 17.0:
            crossings.append((msg.x_m, msg.obstacles[0].x_m))

    run = inproc.run(sc, taps={"sim/truth": truth, "control/guidance": lambda g: states.add(g.state),
                               "perception/tracks": lambda t: tracks.extend(t.tracks)})
    return run.result, crossings[0], states, tracks


def test_a_vessel_crossing_from_abeam_out_of_the_sonars_sector_is_given_way_to_from_its_reports():
    """colregs-crossing-ais: from 65 degrees on the bow, on a collision course, the vessel stays
    outside the sonar's sector until a few metres off. From its AIS reports the planner knows it
    from the first one (31 m off), finds that no path in view passes astern of it, takes the way
    off and lets it cross, then goes on astern of it. On 2026-12-15: 6.2 m clear, 91 s to the
    goal; the sonar alone: 0.3 m."""
    r, (own_x, vessel_x), states, tracks = crossing_run(ais=True)
    assert r["reached_goal"] and not r["collided"] and r["min_inoffensive_distance_m"] > 4.0, r["ended"]
    assert "giving_way" in states
    assert vessel_x < own_x - 5.0  # we crossed its course astern of it, well after it had passed
    first = next(t for t in tracks if t.mmsi)
    assert first.encounter == "crossing_give_way"
    alone, _, alone_states, _ = crossing_run(ais=False)
    assert "giving_way" not in alone_states
    assert alone["min_inoffensive_distance_m"] < r["min_inoffensive_distance_m"] - 3.0
