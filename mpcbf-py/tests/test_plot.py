"""Figures: the project's SVGs for notebooks, and a matplotlib plot to a
file, read back as an image."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

import numpy as np  # noqa: E402

import mpcbf  # noqa: E402


def test_svg_for_notebooks(linear2d):
    run = linear2d.simulate(scenario="start_a", steps=100)
    svg = run._repr_svg_()
    assert svg.lstrip().startswith("<svg") or svg.lstrip().startswith("<?xml")
    assert "linear2d" in svg
    ts = run.timeseries_svg()
    # The time axis is in seconds (dt = 0.01 s).
    assert "time t (s)" in ts and "step k" not in ts.replace("step k = t", "")
    # The set functions are named after their islands.
    assert "h: upper" in ts and "h_1" not in ts


def test_plot_written_to_a_file(tmp_path, linear2d):
    import matplotlib.image

    run = linear2d.simulate(scenario="start_c", steps=100)
    path = tmp_path / "run.png"
    fig = run.plot(path)
    assert len(fig.axes) == 3
    assert fig.axes[2].get_xlabel() == "time t (s), dt = 0.01 s"
    # The legends name the spec's states and inputs, and the shading.
    assert [t.get_text() for t in fig.axes[0].get_legend().get_texts()] == ["x", "y", "input not certified"]
    assert fig.axes[1].get_legend().get_texts()[0].get_text() == "u"
    img = matplotlib.image.imread(path)
    assert img.shape[0] > 300 and img.shape[1] > 400
    # Not a blank page: the lines put many distinct colours on it.
    assert len(np.unique(img.reshape(-1, img.shape[2]), axis=0)) > 20
