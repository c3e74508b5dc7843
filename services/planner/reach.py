"""Whether the goal is out of reach: what one plan says of the goal (`GoalVerdict`), and
the verdict that evidence ripens into over time (`Reachability`)."""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

from ...schemas.messages import APPROACH_BLOCKED, APPROACH_UNREACHABLE, GOAL_BLOCKED, START_BLOCKED, UNREACHABLE


class GoalVerdict(enum.Enum):
    """What one plan, or one look at the view without planning, says of the goal."""

    REACHABLE = "reachable"
    START_BLOCKED = "start blocked"  # the vehicle inside a zone: nothing learnt of the goal
    BLOCKED = "goal blocked"  # the goal inside a zone
    WALLED_OFF = "walled off"  # no way through the zones from the vehicle to the goal

    @classmethod
    def of(cls, reason: str) -> GoalVerdict:
        """The verdict a plan's reason (Path.reason) carries."""
        return _OF_REASON.get(reason, cls.REACHABLE)

    @property
    def out_of_reach(self) -> bool:
        return self in (GoalVerdict.BLOCKED, GoalVerdict.WALLED_OFF)

    @property
    def approach_reason(self) -> str:
        """The reason of a plan that approaches a goal this verdict puts out of reach."""
        return APPROACH_BLOCKED if self is GoalVerdict.BLOCKED else APPROACH_UNREACHABLE


_OF_REASON = {START_BLOCKED: GoalVerdict.START_BLOCKED, GOAL_BLOCKED: GoalVerdict.BLOCKED,
              APPROACH_BLOCKED: GoalVerdict.BLOCKED, UNREACHABLE: GoalVerdict.WALLED_OFF,
              APPROACH_UNREACHABLE: GoalVerdict.WALLED_OFF}


SQUEEZE_SPENT = 3  # see Reachability.squeeze_spent


@dataclass
class Reachability:
    """Whether the goal is out of reach: every plan for `after_s` found it blocked or walled
    off while the goal itself was in the sonar's view (the evidence is about the goal, not
    about the edge of the view it is projected onto when farther away), and the vehicle,
    approaching as near as is safe, has come no nearer for half that time (so it holds near
    the goal, not where the wall was first seen). Plans that reach the goal clear the
    verdict; plans made with the goal out of view leave it as it is."""

    since_s: float | None = None
    unreachable: bool = False
    reached_in_a_row: int = 0
    clear_after: int = 3  # plans reaching the goal in a row that clear the verdict (one is a missed echo)
    nearest_m: float = math.inf
    nearer_at_s: float = -math.inf
    progress_m: float = 0.5  # coming this much nearer is progress
    blocked_from_s: float | None = None  # since when every plan has started inside a zone
    # the zones have kept the goal out of reach for `squeeze_after_s` of `update`, and the
    # vehicle, as near as is safe, has come no nearer for as long: narrow passages may be
    # tried, for the rest of the mission (latched: a passage found is no reason to stop
    # looking for one). Not while still approaching: from afar the gaps a ring's unseen piles
    # leave pass for passages
    squeeze: bool = False
    # squeezing, the vehicle has come no nearer for `SQUEEZE_SPENT` x squeeze_after_s: the
    # passages are not ways to the goal (a ring's gaps that close as its piles are seen), and
    # narrow passages are not tried again this mission
    squeeze_spent: bool = False
    evidence: GoalVerdict = GoalVerdict.REACHABLE  # the latest verdict that put the goal out of reach (for the log)

    def _evidence_s(self, now: float) -> float:
        """How long the goal has been judged out of reach, less the time spent inside zones."""
        inside = now - self.blocked_from_s if self.blocked_from_s is not None else 0.0
        return now - self.since_s - inside

    def update(self, verdict: GoalVerdict, goal_in_view: bool, now: float, after_s: float, distance_m: float = 0.0,
               squeeze_after_s: float = math.inf) -> bool:
        """Returns whether the verdict changed. `distance_m`: from the vehicle to the goal."""
        if distance_m < self.nearest_m - self.progress_m or now < self.nearer_at_s:
            self.nearest_m, self.nearer_at_s = distance_m, now
        if after_s <= 0:
            return False
        # Inside a zone nothing is learnt of the goal, and that time does not count as evidence:
        # otherwise one old "walled off" would ripen over half a minute of such plans into a
        # verdict, and hold a boat short of a goal it could reach.
        if verdict is GoalVerdict.START_BLOCKED and not self.unreachable:
            if self.blocked_from_s is None:
                self.blocked_from_s = now
        elif self.blocked_from_s is not None:
            if self.since_s is not None:
                self.since_s += now - self.blocked_from_s
            self.blocked_from_s = None
        if goal_in_view and verdict is not GoalVerdict.START_BLOCKED:  # otherwise no evidence either way
            if not verdict.out_of_reach:
                self.reached_in_a_row += 1
                if self.reached_in_a_row >= self.clear_after:
                    self.since_s = None
            else:
                self.reached_in_a_row = 0
                self.evidence = verdict
                if self.since_s is None or now < self.since_s:
                    self.since_s = now
        evidence_s = self._evidence_s(now) if self.since_s is not None else -math.inf
        held_s = now - self.nearer_at_s  # since the vehicle last came nearer
        if self.squeeze and held_s >= SQUEEZE_SPENT * squeeze_after_s:
            self.squeeze, self.squeeze_spent = False, True
        self.squeeze |= not self.squeeze_spent and evidence_s >= squeeze_after_s and held_s >= squeeze_after_s
        # once given, the verdict stands until plans reach the goal again: coming half a metre
        # nearer (the GPS's noise, holding) is no evidence (it undid a ring's verdict at once)
        unreachable = evidence_s >= after_s and (held_s >= after_s / 2 or self.unreachable)
        changed, self.unreachable = unreachable != self.unreachable, unreachable
        return changed
