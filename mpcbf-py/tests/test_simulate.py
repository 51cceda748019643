"""Closed loops from Python: the CLI's JSON to the bit, arrays of the
documented shapes, the continuous plant, and the controller step by step."""

from __future__ import annotations

import threading

import numpy as np
import pytest

import mpcbf
from conftest import SPECS, mpcbf_gen, mpcbf_gen_json, without_times


def test_runs_equal_the_cli_json_bit_for_bit(linear2d):
    cli = mpcbf_gen_json("simulate", "specs/linear2d.mpcbf", "--trajectory")
    assert [r["start"] for r in cli] == ["start_a", "start_b", "start_c"]
    for expected in cli:
        run = linear2d.simulate(scenario=expected["start"])
        # JSON floats round-trip exactly, so equality here is bit equality.
        assert without_times(run.json) == without_times(expected)
        assert run.x.tolist() == expected["trajectory"]["x"]


def test_array_shapes_and_meaning(linear2d):
    run = linear2d.simulate(x0=[0.75, -0.25], steps=120)
    k = 120
    assert run.t.shape == (k + 1,) and run.x.shape == (k + 1, 2)
    assert run.u.shape == (k, 1)
    for a in (run.status, run.certified, run.margin, run.set, run.waypoint):
        assert a.shape == (k,)
    # t is in seconds: dt = 0.01 s.
    assert run.dt == 0.01
    assert np.allclose(run.t, 0.01 * np.arange(k + 1), rtol=0, atol=1e-15)
    assert run.x[0].tolist() == [0.75, -0.25]
    # The summary's counts are the arrays' (within 1e-12 for the margin).
    assert run.violations == int((run.margin < 0).sum())
    assert run.statuses["not_certified"] == int((run.status == "not_certified").sum())
    assert abs(run.min_margin - run.margin.min()) <= 1e-12
    assert run.certified.tolist() == [mpcbf.Status(s).certified for s in run.status]
    # The start is outside every set's reach at first: the paper's example.
    assert run.status[0] == "not_certified" and run.set[0] == -1
    certified_sets = run.set[run.certified]
    assert np.all((certified_sets >= 0) & (certified_sets < len(run.set_names)))
    assert run.margin_between.size == 0
    assert np.all(np.abs(run.u) <= 1 + 1e-12)


def test_continuous_plant_run():
    c = mpcbf.load(SPECS / "van_der_pol_continuous.mpcbf").certify()
    run = c.simulate(scenario="from_left", steps=300, plant="continuous", substeps=10)
    assert run.plant == "continuous" and run.plant_certified is True
    assert run.margin_between.shape == (300,)
    # The certificate covers this plant: no violation under certified input,
    # at the samples or between them.
    assert not np.any((run.margin < 0) & run.certified)
    assert not np.any((run.margin_between < 0) & run.certified)
    assert run.plant_gap > 0
    # A discrete-time spec has no continuous plant to run.
    vdp = mpcbf.load(SPECS / "van_der_pol.mpcbf").certify()
    if vdp.sampling_gap is None:
        with pytest.raises(mpcbf.PlantError) as e:
            vdp.simulate(plant="continuous")
        assert e.value.code == "plant"


def test_controller_replays_the_run(linear2d):
    run = linear2d.simulate(scenario="start_c", steps=150)
    ctrl = linear2d.controller()
    for k in range(150):
        u, status = ctrl.step(run.x[k])
        assert u.tolist() == run.u[k].tolist(), k
        assert status.value == run.status[k]
    info = ctrl.info()
    assert info["status"] == mpcbf.Status(run.status[-1])
    assert info["iterations"] >= 0 and info["subproblems"] >= 1
    states, inputs, s = ctrl.plan()
    assert states.shape == (11, 2) and inputs.shape == (10, 1)
    assert s == run.set[-1] and states[0].tolist() == run.x[149].tolist()
    ctrl.reset()
    assert ctrl.plan() is None and ctrl.info()["status"] is None


def test_filter_and_bad_input(linear2d):
    ctrl = linear2d.controller()
    # A non-finite state is a status, not an exception, and the input stays
    # in its box.
    u, st = linear2d.controller().step([float("nan"), 0.0])
    assert st is mpcbf.Status.INVALID_STATE and not st.certified
    assert -1 <= u[0] <= 1
    u, st = ctrl.filter([0.2, 0.55], [0.5])
    assert st.certified and -1 <= u[0] <= 1
    # With a plan, it applies the plan's next input, which needs no state.
    expected = ctrl.plan().inputs[1].tolist()
    u, st = ctrl.step([0.0, float("inf")])
    assert st is mpcbf.Status.INVALID_STATE
    assert u.tolist() == expected
    with pytest.raises(mpcbf.ArgumentError):
        ctrl.step([0.0, 0.0, 0.0])
    with pytest.raises(mpcbf.SettingsError) as e:
        linear2d.controller(tol=2.0)
    assert e.value.code == "settings"
    with pytest.raises(mpcbf.ArgumentError):
        linear2d.controller(no_such_setting=1)
    with pytest.raises(mpcbf.ArgumentError):
        linear2d.simulate(scenario="nowhere")
    with pytest.raises(mpcbf.ArgumentError):
        linear2d.simulate(controller="pid")


def test_lab_switches_build_the_classic_baseline(linear2d):
    # The lab's switches are not firmware settings, but the Python
    # controller takes them: without terminal sets a step is verified over
    # the horizon only, and says so.
    run = linear2d.simulate(scenario="start_c", steps=1)
    _, st = linear2d.controller(terminal_sets=False).step(run.x[0])
    assert st is mpcbf.Status.HORIZON_ONLY and not st.certified
    _, st = linear2d.controller().step(run.x[0])
    assert st is not mpcbf.Status.HORIZON_ONLY and st.value == run.status[0]
    with pytest.raises(mpcbf.ArgumentError):
        linear2d.controller(terminal_sets=3.5)


def test_one_controller_per_thread(linear2d):
    run = linear2d.simulate(scenario="start_b", steps=200)
    results = {}

    def drive(name):
        ctrl = linear2d.controller()
        results[name] = [ctrl.step(x)[0].tolist() for x in run.x[:-1]]

    threads = [threading.Thread(target=drive, args=(i,)) for i in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert results[0] == results[1] == run.u.tolist()
