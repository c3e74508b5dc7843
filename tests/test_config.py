"""Configuration files and scenario files: clear errors that name the key at fault."""

import pytest

from sonarnav.services.shell import runtime
from sonarnav.services.shell.config import ConfigError, from_dict, load_toml
from sonarnav.services.shell.registry import SERVICES, service_class
from sonarnav.tools.running import scenario


@pytest.mark.parametrize("name", sorted(SERVICES))
def test_example_config_parses_back(name, tmp_path):
    cls = service_class(name)
    text = runtime.example_config(cls)
    p = tmp_path / f"{name}.toml"
    p.write_text(text)
    cfg = load_toml(runtime.config_class(cls), p)
    assert cfg.runtime.vehicle == "asv1"


def test_unknown_key_is_named(tmp_path):
    p = tmp_path / "planner.toml"
    p.write_text("[params]\nreplan_periode_s = 2.0\n")
    with pytest.raises(ConfigError, match=r"unknown key 'replan_periode_s' in \[params\]"):
        runtime.load_service_config(service_class("planner"), str(p))


def test_wrong_type_is_named(tmp_path):
    p = tmp_path / "guidance.toml"
    p.write_text('[params]\nkh_per_deg = "two"\n')
    with pytest.raises(ConfigError, match="params.kh_per_deg: expected a number"):
        runtime.load_service_config(service_class("guidance"), str(p))


def test_broken_toml_and_missing_file(tmp_path):
    p = tmp_path / "bad.toml"
    p.write_text("[params\n")
    with pytest.raises(ConfigError, match="not valid TOML"):
        runtime.load_service_config(service_class("guidance"), str(p))
    with pytest.raises(ConfigError, match="no such file"):
        runtime.load_service_config(service_class("guidance"), str(tmp_path / "nope.toml"))


def test_value_checks_explain_themselves():
    with pytest.raises(ConfigError, match="rate_hz must be in"):
        from_dict(runtime.config_class(service_class("sonar")), {"params": {"rate_hz": 40.0}})
    with pytest.raises(ConfigError, match="runtime.clock must be"):
        from_dict(runtime.config_class(service_class("sonar")), {"runtime": {"clock": "sundial"}})


def test_builtin_scenarios_load():
    names = scenario.builtin_names()
    assert "paper-static" in names
    for n in names:
        sc = scenario.load(n)
        assert sc.name == n


def test_scenario_errors(tmp_path):
    text = scenario.builtin_text("paper-static")
    p = tmp_path / "s.toml"
    p.write_text(text.replace("radius_m = 0.5               # r_obs", "radius_m = 0.5\nradious = 2"))
    with pytest.raises(ConfigError, match=r"unknown key 'radious' in \[obstacles\[0\]\]"):
        scenario.load(str(p))
    p.write_text(text + "\n[weather]\nwind = 3\n")
    with pytest.raises(ConfigError, match="unknown key 'weather'"):
        scenario.load(str(p))
    p.write_text(text.replace("goal_m = [0.0, 20.0]", "goal_m = [0.0]"))
    with pytest.raises(ConfigError, match="mission.goal_m: expected 2 values"):
        scenario.load(str(p))
    with pytest.raises(ConfigError, match="unknown scenario 'nowhere'"):
        scenario.load("nowhere")


@pytest.mark.parametrize("change, error", [
    (("surge_ref = 22", "surge_ref = 150"), r"mission: surge_ref 150 is outside -100..100"),
    (("surge_ref = 22", "surge_ref = -101"), r"mission: surge_ref -101 is outside"),
    (("goal_m = [0.0, 20.0]", "goal_m = [0.0, 9000.0]"), r"mission: goal_m \[0.0, 9000.0\] must be finite and within"),
    (("goal_m = [0.0, 20.0]", "goal_m = [0.0, 0.2]"), r"goal_m \[0.0, 0.2\] is within waypoint_radius_m of start_m"),
    (("goal_m = [0.0, 20.0]", "goal_m = [0.0, 10.2]"), r"mission.goal_m \[0.0, 10.2\] is inside obstacles\[0\]"),
    (("start_m = [0.0, 0.0]", "start_m = [0.0, 9.2]"), r"obstacles\[0\] .* overlaps the vehicle at mission.start_m"),
])
def test_scenario_check_refuses_what_a_run_would_refuse(change, error):
    """A value the services would reject mid-run (the Mission message's ranges) or a world
    that cannot be run is refused when the scenario is read, naming the key."""
    text = scenario.builtin_text("paper-static")
    assert change[0] in text
    with pytest.raises(ConfigError, match=error):
        scenario.parse(text.replace(change[0], change[1], 1), "mine.toml")


def test_a_start_next_to_a_pile_inside_its_protection_zone_is_allowed():
    text = scenario.builtin_text("paper-static").replace("start_m = [0.0, 0.0]", "start_m = [0.0, 8.4]", 1)
    assert scenario.parse(text, "berth.toml").mission.start_m == (0.0, 8.4)  # 1.6 m off: inside r_pro, no overlap
