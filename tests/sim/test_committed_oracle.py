"""The committed oracle (dagger.expert=committed): the oracle, with turn directions a student can predict."""

from __future__ import annotations

import math

from lanav.sim.agent import AgentState
from lanav.sim.experts import CommittedOracle, OracleExpert
from lanav.sim.types import MOVE_FORWARD, TURN_LEFT, TURN_RIGHT, Episode, Goal, ViewPoint
from tests.encoders.test_aligned import _box_home


def _episode():
    vp = ViewPoint((2.0, 0.0, 2.2), (0.0, 0.0, 0.0, 1.0))
    return Episode("0", "box", (2.0, 0.0, 3.2), (0.0, 0.0, 0.0, 1.0), "chair",
                   [Goal("chair", "box_0", (2.0, 0.3, 1.3), [vp])], 1.0, 1.0)


def test_new_turn_out_of_sight_goes_left_in_sight_goes_the_oracles_way():
    home, ep = _box_home(), _episode()
    right_of_goal = AgentState(2.0, 3.2, math.radians(90))       # the oracle turns right; no goal in sight
    c = CommittedOracle(home, ep)
    assert OracleExpert(home, ep).act(right_of_goal) == TURN_RIGHT
    assert not c.goal_in_sight(right_of_goal) and c.act(right_of_goal) == TURN_LEFT
    near = AgentState(2.0, 3.2, math.radians(30))                # in sight, 30 degrees off: the oracle's right
    c2 = CommittedOracle(home, ep)
    assert c2.goal_in_sight(near) and c2.act(near) == OracleExpert(home, ep).act(near) == TURN_RIGHT


def test_a_turn_in_progress_keeps_its_direction_until_the_oracle_goes_forward():
    """From 90 degrees right of the goal, searching left: it keeps turning left all the way round (the
    oracle would turn back right at once), then goes forward where the oracle does."""
    home, ep = _box_home(), _episode()
    c = CommittedOracle(home, ep)
    turn = math.radians(30)
    h, labels = math.radians(90), []
    for _ in range(14):
        a = c.act(AgentState(2.0, 3.2, h))
        labels.append(a)
        if a != TURN_LEFT:
            break
        h += turn                                                  # execute it
    assert labels == [TURN_LEFT] * 9 + [MOVE_FORWARD]
    assert abs(math.atan2(math.sin(h), math.cos(h))) < 1e-9        # facing the goal
    # an executed right turn is continued even where the oracle would now turn left
    c3 = CommittedOracle(home, ep)
    c3.act(AgentState(2.0, 3.2, math.radians(-30)))               # (its label: left, in sight)
    s = AgentState(2.0, 3.2, math.radians(-60))                    # but the student turned right
    assert OracleExpert(home, ep).act(s) == TURN_LEFT
    assert c3.executed_turn(s) == TURN_RIGHT and c3.act(s) == TURN_RIGHT


def test_approaching_oracle_walks_on_to_the_view_points_closest_to_the_object():
    from lanav.sim.experts import ApproachingOracle
    from lanav.sim.types import STOP

    home = _box_home()
    vps = [ViewPoint((2.0, 0.0, z), (0.0, 0.0, 0.0, 1.0)) for z in (1.9, 2.2, 2.5)]   # 0.6, 0.9, 1.2 m from the centre
    ep = Episode("0", "box", (2.0, 0.0, 3.2), (0.0, 0.0, 0.0, 1.0), "chair",
                 [Goal("chair", "box_0", (2.0, 0.3, 1.3), vps)], 0.7, 0.7)
    a = ApproachingOracle(home, ep)
    assert sorted(a.targets[:, 1].tolist()) == [1.9, 2.2]          # within 0.5 m of the closest one
    at_edge = AgentState(2.0, 2.5, 0.0)
    assert OracleExpert(home, ep).act(at_edge) == STOP               # the oracle stops at the outer view point
    assert a.act(at_edge) == MOVE_FORWARD                            # this one walks on
    assert ApproachingOracle(home, ep).act(AgentState(2.0, 2.2, 0.0)) == STOP
