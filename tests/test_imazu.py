"""The Imazu problems' construction and checks (tools/studies/imazu.py); the runs themselves:
`sonarnav study imazu` (tests/integration/test_harbour.py runs one case)."""

import math

import pytest

from sonarnav.services.planner import colregs
from sonarnav.tools.studies import imazu


def test_there_are_22_problems_of_one_to_three_vessels():
    assert sorted(imazu.PROBLEMS) == list(range(1, 23))
    counts = [len(imazu.PROBLEMS[p]) for p in range(1, 23)]
    assert counts == [1] * 4 + [2] * 8 + [3] * 10


@pytest.mark.parametrize("problem", range(1, 23))
def test_every_vessel_would_meet_the_boat_at_one_point_at_one_time(problem):
    meet = (0.0, imazu.SPEED_M_S * imazu.MEET_AFTER_S)
    for o in imazu.vessels(problem):
        x, y = o.x_m + o.vx_m_s * imazu.MEET_AFTER_S, o.y_m + o.vy_m_s * imazu.MEET_AFTER_S
        assert math.dist((x, y), meet) < 0.01


@pytest.mark.parametrize("problem, expected", [
    (1, (colregs.HEAD_ON,)), (2, (colregs.GIVE_WAY,)), (3, (colregs.OVERTAKING,)), (4, (colregs.STAND_ON,)),
    (5, (colregs.HEAD_ON, colregs.GIVE_WAY)), (13, (colregs.HEAD_ON, colregs.STAND_ON, colregs.STAND_ON)),
    (16, (colregs.STAND_ON, colregs.STAND_ON, colregs.GIVE_WAY)),
    (22, (colregs.OVERTAKING, colregs.GIVE_WAY, colregs.GIVE_WAY)),
])
def test_the_rules_class_the_vessels_as_the_problems_mean_them(problem, expected):
    assert imazu.situations(problem) == expected


def test_a_case_carries_ais_or_not_and_refuses_a_problem_that_is_not_one():
    with_ais, without = imazu.case(13, True), imazu.case(13, False)
    assert all(o.ais_mmsi for o in with_ais.scenario.obstacles) and not any(o.ais_mmsi for o in without.scenario.obstacles)
    assert len({o.ais_mmsi for o in with_ais.scenario.obstacles}) == 3
    assert with_ais.scenario.mission.goal_m == (0.0, imazu.GOAL_AHEAD_M)
    with pytest.raises(ValueError, match="1-22"):
        imazu.case(23, True)


def enc(i, cpa_id, side, penalties=(), bow=None):
    return {"obstacle": i, "cpa_id_m": cpa_id, "passed_on": side, "penalties": list(penalties), "crossed_bow_m": bow}


GOOD = {"collided": False, "reached_goal": True, "encounters": [enc(0, 3.0, "port"), enc(1, 4.0, "port")]}


@pytest.mark.parametrize("change, wrong", [
    ({}, []),
    ({"collided": True, "collision_time_s": 41.2}, ["collided at 41.2 s"]),
    ({"reached_goal": False, "ended": "time limit"}, ["did not arrive: time limit"]),
    ({"encounters": [enc(0, 0.2, "port"), enc(1, 4.0, "port")]}, ["vessel 1 (head_on): closest 0.20 m, outside 0.5-30.0 m"]),
    ({"encounters": [enc(0, 3.0, "starboard"), enc(1, 4.0, "port")]}, ["vessel 1 (head_on): passed on our starboard, not our port"]),
    ({"encounters": [enc(0, 3.0, "port"), enc(1, 4.0, "port", ["rule 15: turned 40 deg to port"])]},
     ["vessel 2 (crossing_give_way): rule 15: turned 40 deg to port"]),
    ({"encounters": [enc(0, 3.0, "port")]}, ["vessel 2: never came near"]),
    ({"encounters": [enc(0, 3.0, "port"), enc(1, 4.0, "starboard", bow=6.5)]},
     ["vessel 2 (crossing_give_way): crossed ahead of it 6.5 m off"]),
    ({"encounters": [enc(0, 3.0, "port"), enc(1, 4.0, "starboard", bow=14.0)]}, []),  # far ahead: no risk
])
def test_a_run_passes_only_when_every_check_holds(change, wrong):
    assert imazu.check(imazu.case(5, True), {**GOOD, **change}) == wrong


def test_the_report_counts_what_passed_with_and_without_ais():
    row = {"problem": 1, "ais": True, "situations": ["head_on"], "outcome": "arrived", "cpa_id_m": [2.1],
           "passed_on": ["port"], "time_to_goal_s": 90.0, "path_over_straight": 1.05, "failures": []}
    failed = {**row, "ais": False, "failures": ["vessel 1 (head_on): rule 14: turned 25 deg to port"]}
    text = imazu.report([row, failed])
    assert "**1 of 2 cases pass** (1 of 1 with AIS, 0 of 1 without)" in text
    assert "| 1 | yes | head_on | arrived | 2.10 | port | 90.0 | 1.05 | pass |" in text
    assert "rule 14: turned 25 deg to port |" in text and "within 10 m" in text


def test_problem_2_given_way_to_with_ais_passes_on_the_study_engine(tmp_path):
    """One case through the study's own path (a local Dask cluster): its row, report and file."""
    import json

    done = imazu.run_study(str(tmp_path), workers=1, problems=(2,), ais_modes=(True,))
    assert done["failed"] == 0, done["rows"][0]["failures"]
    (row,) = json.loads((tmp_path / "results.json").read_text())
    assert row["situations"] == ["crossing_give_way"] and row["outcome"] == "arrived"
    assert row["crossed_bow_m"] == [None] and row["cpa_id_m"][0] >= imazu.SAFE_ID_M
    assert "**1 of 1 cases pass**" in (tmp_path / "report.md").read_text()
    assert (tmp_path / "scenarios" / "imazu-02.toml").exists()


def test_problem_3_overtaking_without_ais_passes_in_process():
    row = imazu.run_case(imazu.case(3, False))
    assert row["failures"] == [] and row["situations"] == ["overtaking"], row


@pytest.mark.parametrize("ais", [True, False])
def test_problem_4_stood_on_for_is_let_cross_ahead_with_no_turn_to_port(ais):
    """A vessel from our port bow on a course 45° off ours: stopped for it, the vehicle waits
    until it has crossed ahead, rather than going round its stern while it is still on our
    port side (rule 17(c))."""
    row = imazu.run_case(imazu.case(4, ais))
    assert row["failures"] == [] and row["situations"] == ["crossing_stand_on"], row


def test_problem_10_a_vessel_converging_at_our_speed_is_dropped_astern_of_not_chased():
    """Two vessels with AIS, one crossing from starboard and one from our port quarter on a
    course 15° off ours at our own speed: going round the second's bow, the vehicle ran
    alongside it past the goal; it now takes the way off, lets it draw ahead, and arrives."""
    row = imazu.run_case(imazu.case(10, True))
    assert row["failures"] == [] and row["outcome"] == "arrived", row
