"""compare, roa and montecarlo from Python: the CLI's reports, as arrays;
long jobs release the GIL and stop on Ctrl-C."""

from __future__ import annotations

import _thread
import threading
import time

import numpy as np
import pytest

import mpcbf
from conftest import SPECS, mpcbf_gen_json, without_times


def test_compare_equals_the_cli(linear2d):
    cmp = linear2d.compare(steps=60)
    cli = mpcbf_gen_json("compare", "specs/linear2d.mpcbf", "--steps", "60")
    assert without_times(cmp.table) == without_times(cli)
    run = cmp.run("start_a", "classic")
    assert run.summary["controller"] == "classic" and run.x.shape == (61, 2)
    assert "<svg" in cmp.phase_svg("start_a")


def test_roa_equals_the_cli(linear2d):
    roa = linear2d.roa(grid=5, steps=40)
    cli = mpcbf_gen_json("roa", "specs/linear2d.mpcbf", "--grid", "5", "--steps", "40")
    assert roa.report == cli
    assert roa.outcomes["mpcbf"].shape == (5, 5)
    assert roa.x.shape == (5,) and roa.x[0] == cli["bounds"][0][0]
    for name, counts in roa.counts.items():
        cells = roa.outcomes[name]
        assert counts["reached"] == int((cells == "reached").sum())
        assert counts["unsafe_starts"] == int((cells == "unsafe_start").sum())


def test_montecarlo_equals_the_cli(linear2d):
    mc = linear2d.montecarlo(runs=16, seed=3, steps=40)
    cli = mpcbf_gen_json("montecarlo", "specs/linear2d.mpcbf", "--runs", "16", "--seed", "3", "--steps", "40")
    assert without_times(mc.report) == without_times(cli)
    assert mc.violations_under_certified_inputs == 0
    assert mc.times_us.shape == (16 * 40,) and np.all(mc.times_us > 0)


def test_long_jobs_release_the_gil_and_honour_ctrl_c(linear2d):
    ticks = []
    stop = threading.Event()

    def count():
        while not stop.is_set():
            ticks.append(time.monotonic())
            time.sleep(0.005)

    counter = threading.Thread(target=count)
    counter.start()
    timer = threading.Timer(0.5, _thread.interrupt_main)
    t0 = time.monotonic()
    timer.start()
    try:
        with pytest.raises(KeyboardInterrupt):
            # Several seconds of work: interrupted long before it ends.
            linear2d.montecarlo(runs=3000, steps=150)
    finally:
        stop.set()
        counter.join()
        timer.cancel()
    elapsed = time.monotonic() - t0
    assert elapsed < 2.0, elapsed
    # The other thread ran while the job did (the GIL was released).
    during = [t for t in ticks if t0 + 0.05 < t < t0 + 0.45]
    assert len(during) >= 20, len(during)
