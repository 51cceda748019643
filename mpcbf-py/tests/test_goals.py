"""Goals and references chosen at run time, from Python: the controller's
``set_goal`` and ``set_reference`` are the runtime's, and a scenario's goal
tour reports its legs as the CLI does."""

from __future__ import annotations

import numpy as np
import pytest

import mpcbf
from conftest import ROOT, mpcbf_gen_json, without_times

GOALS = ROOT / "tests" / "goals"


@pytest.fixture(scope="module")
def tour():
    return mpcbf.load(GOALS / "double_integrator_goals.mpcbf").certify()


def test_set_goal_switches_and_refuses_unknown_goals(tour):
    ctl = tour.controller()
    assert ctl.goals == ["east", "west", "north", "south"]
    assert ctl.goal == "east"
    ctl.set_goal("north")
    assert ctl.goal == "north"
    with pytest.raises(mpcbf.ArgumentError, match="not one of the spec's goals"):
        ctl.set_goal("up")
    assert ctl.goal == "north"
    # From inside `west`'s island the follower proves a bound toward north.
    _, status = ctl.step([-1.2, 0.0, 0.0, 0.0])
    assert status.certified
    assert ctl.info()["arrival"] is not None


def test_set_reference_tracks_and_refuses_bad_references(tour):
    ctl = tour.controller()
    n = 8
    with pytest.raises(mpcbf.ArgumentError, match="a reference has 9 states"):
        ctl.set_reference(np.zeros((n, 4)), np.zeros((n, 2)))
    bad = np.zeros((n + 1, 4))
    bad[2, 1] = np.nan
    with pytest.raises(mpcbf.ArgumentError, match="NaN"):
        ctl.set_reference(bad, np.zeros((n, 2)))
    x_ref = np.tile([1.2, 0.0, 0.0, 0.0], (n + 1, 1))
    ctl.set_reference(x_ref, np.zeros((n, 2)))
    _, status = ctl.step([1.0, 0.1, 0.0, 0.0])
    assert status.certified
    assert ctl.info()["arrival"] is None, "no arrival bound while a reference is set"
    ctl.clear_reference()
    _, status = ctl.step([1.0, 0.1, 0.0, 0.0])
    assert status.certified


def test_a_goal_tour_reports_its_legs_as_the_cli(tour):
    run = tour.simulate(scenario="tour")
    cli = mpcbf_gen_json("simulate", str(GOALS / "double_integrator_goals.mpcbf"))
    cli_tour = next(r for r in cli if r["start"] == "tour")
    assert without_times(run.summary) == without_times(cli_tour)
    legs = run.summary["goals"]
    assert [leg["goal"] for leg in legs] == ["west", "north", "east", "west"]
    for leg in legs:
        assert leg["island_reached_at"] - leg["from"] <= leg["bound"]
