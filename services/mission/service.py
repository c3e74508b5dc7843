"""mission: holds the mission in force, publishes it (and again every second, for
services that start later), answers the shore's mission commands on mission/ack, and tells
the shore there, unasked, when the planner finds the goal unreachable (and reachable again)."""

from __future__ import annotations

import logging
from dataclasses import dataclass

from ...schemas import messages as m
from ..shell.runtime import Service
from .core import MissionLimits, MissionPlan, apply

log = logging.getLogger("sonarnav")


@dataclass(frozen=True)
class MissionParams:
    mission_id: str = "asv1-mission"
    vehicle_radius_m: float = 0.5
    start_active: bool = False  # on a boat, wait for the shore's "resume" before moving
    plan: MissionPlan = MissionPlan()
    limits: MissionLimits = MissionLimits()


class MissionManager(Service):
    name = "mission"
    Params = MissionParams
    subscribes = ("mission/command", "nav/pose", "planning/path")
    publishes = ("mission/current", "mission/ack")
    period_s = 1.0
    watch_alive = "shore-$*"  # the shore station's liveliness: the state of the radio link

    def __init__(self, params: MissionParams, bus):
        super().__init__(params, bus)
        # validated here: a bad mission is a configuration error
        self.mission = params.plan.message(params.mission_id, params.vehicle_radius_m, params.start_active)
        self.position = None
        self.revision = 0
        self.commands = 0
        self.refused = 0
        self.shore: set[str] = set()
        self.link_changes = 0
        self.link_since = 0.0
        self.goal_unreachable = False

    def on_message(self, suffix, msg, now):
        if suffix == "nav/pose":
            self.position = (msg.x_m, msg.y_m)
            return
        if suffix == "planning/path":
            if msg.goal_unreachable != self.goal_unreachable:
                self.goal_unreachable = msg.goal_unreachable
                where = f" at ({self.position[0]:.1f}, {self.position[1]:.1f}) m" if self.position else ""
                if msg.goal_unreachable:
                    text = (f"goal {list(self.mission.goal_m)} unreachable ({msg.reason}): holding{where}; "
                            "send a new goal or stop")
                    log.warning("mission: %s", text)
                else:
                    text = f"goal {list(self.mission.goal_m)} reachable again: going on"
                    log.info("mission: %s", text)
                self._ack(now, "", True, text, event="goal_unreachable" if msg.goal_unreachable else "goal_reachable")
            return
        self.commands += 1
        new, accepted, reason = apply(self.mission, msg, self.position, self.params.limits, self.revision + 1)
        if accepted:
            if new.mission_id != self.mission.mission_id:
                self.revision += 1
                self.goal_unreachable = False  # a new goal: the planner judges it afresh
            self.mission = new
            log.info("mission: %s accepted (%s)", msg.command, new.mission_id)
            self.iterate(now)
        else:
            self.refused += 1
            log.warning("mission: %s refused: %s", msg.command, reason)
        self._ack(now, msg.command_id, accepted, reason)

    def on_alive(self, name, alive, now):
        was_up = bool(self.shore)
        (self.shore.add if alive else self.shore.discard)(name)
        if bool(self.shore) != was_up:
            self.link_changes += 1
            if was_up:
                log.warning("mission: shore link lost (%s gone); carrying on with %s", name, self.mission.mission_id)
            else:
                down = f" after {now - self.link_since:.1f} s" if self.link_changes > 1 else ""
                log.info("mission: shore link up (%s)%s", name, down)
            self.link_since = now

    def on_rejected(self, suffix, error, now):
        if suffix == "mission/command":
            self.refused += 1
            self._ack(now, "", False, f"malformed command: {error}")

    def _ack(self, now, command_id, accepted, reason, event=""):
        self.bus.publish("mission/ack", m.MissionAck(stamp_s=max(0.0, now), command_id=command_id, accepted=accepted,
                                                     reason=reason[:500], mission_id=self.mission.mission_id,
                                                     event=event))

    def iterate(self, now):
        self.bus.publish("mission/current", self.mission)

    def detail(self):
        return {"commands": self.commands, "refused": self.refused, "revision": self.revision,
                "shore_link_up": 1.0 if self.shore else 0.0, "shore_link_changes": self.link_changes,
                "goal_unreachable": float(self.goal_unreachable)}
