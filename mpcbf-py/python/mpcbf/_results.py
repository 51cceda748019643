"""What the lab returns: runs with numpy arrays, comparisons, the region of
attraction, Monte Carlo tallies, and the sets. The fields are those of the
CLI's JSON (docs/simulate.md), read from the same Rust types, so a run from
Python equals ``mpcbf-gen simulate --json --trajectory`` to the bit."""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from typing import Any, Optional

import numpy as np

from ._controller import Status


@dataclass(frozen=True)
class SetInfo:
    """One verified invariant set ``C_j = {x : (x − x̄)ᵀP(x − x̄) ≤ 1}`` with
    its local law ``u = ū + K(x − x̄)``; every number here was computed or
    checked by verification."""

    name: str
    """The fixed point."""
    center: np.ndarray
    """``x̄``."""
    input: np.ndarray
    """``ū``."""
    P: np.ndarray
    """The shape, n × n."""
    K: np.ndarray
    """The local law's gain, m × n."""
    level: float
    """The level the invariance certificate proves (1, or ``ρ² < 1`` for a
    robust polynomial set)."""
    volume: Optional[float]
    """The set's volume."""
    semi_axes: Optional[np.ndarray]
    """The semi-axes, largest first."""
    contraction: Optional[tuple[float, float]]
    """``(λ, μ)`` of the verified ``V(δ⁺) ≤ λV(δ) + μ``, if the certificate
    makes the claim."""
    arrival_bound: Optional[int]
    """The route follower's proven bound on the steps from anywhere in the
    set to the goal, within the spec's ``goal_tolerance`` (``None``: no
    bound; docs/routing.md)."""
    goal: bool
    """Whether this is the goal's island."""
    margins: Optional[dict]
    """The verified margins."""

    @staticmethod
    def _of(d: dict) -> "SetInfo":
        c = d.get("contraction")
        axes = d.get("semi_axes")
        return SetInfo(
            name=d["name"],
            center=np.asarray(d["center"], dtype=float),
            input=np.asarray(d["input"], dtype=float),
            P=np.asarray(d["P"], dtype=float),
            K=np.asarray(d["K"], dtype=float).reshape(len(d["input"]), len(d["center"])),
            level=float(d["level"]),
            volume=d.get("volume"),
            semi_axes=None if axes is None else np.asarray(axes, dtype=float),
            contraction=None if c is None else (float(c["lambda"]), float(c["mu"])),
            arrival_bound=d.get("arrival_bound"),
            goal=bool(d["goal"]),
            margins=d.get("margins"),
        )


class SimResult:
    """One closed loop: the summary (``violations``, ``goal_reached_at``,
    ``cost``, ``statuses``, ... as attributes and in :attr:`summary`) and
    the trajectory as numpy arrays.

    Arrays, with ``steps`` the number of control steps:

    - ``t`` (steps + 1): time in seconds, ``k·dt`` (steps for a spec without
      ``dt``);
    - ``x`` (steps + 1, nx): the states, the final one included;
    - ``u`` (steps, nu): the inputs applied;
    - ``status`` (steps): each step's status name (:class:`Status` values);
      ``certified`` (steps): whether its input was certified;
    - ``margin`` (steps): the least safe-set margin of the state each step
      led to (negative: unsafe); ``margin_between`` (steps, continuous plant
      only): the least over each sample's RK4 substeps;
    - ``set`` and ``waypoint`` (steps): indices into ``set_names``, ``-1``
      for none.
    """

    def __init__(self, inner, data: dict, names: tuple[str, list[str], list[str]]) -> None:
        self._inner = inner
        self.system, self.state_names, self.input_names = names
        traj = data.pop("trajectory")
        self.summary: dict = data
        """The run's summary, the fields of ``simulate --json``."""
        self.json: dict = {**data, "trajectory": traj}
        """The run exactly as ``simulate --json --trajectory`` prints it."""
        self.dt: Optional[float] = traj["dt"]
        self.t = np.asarray(traj["t"], dtype=float)
        nx = len(traj["x"][0]) if traj["x"] else 0
        self.x = np.asarray(traj["x"], dtype=float).reshape(-1, nx)
        nu = len(traj["u"][0]) if traj["u"] else 0
        self.u = np.asarray(traj["u"], dtype=float).reshape(-1, nu)
        self.status = np.asarray(traj["status"], dtype=str)
        self.certified = np.asarray(traj["certified"], dtype=bool)
        self.margin = np.asarray(traj["margin"], dtype=float)
        self.margin_between = np.asarray(traj["margin_between"], dtype=float)
        self.set = np.asarray([-1 if s is None else s for s in traj["set"]], dtype=int)
        self.waypoint = np.asarray([-1 if s is None else s for s in traj["waypoint"]], dtype=int)
        self.set_names: list[str] = traj["sets"]

    @staticmethod
    def _of(inner, names: tuple[str, list[str], list[str]]) -> "SimResult":
        return SimResult(inner, json.loads(inner.json()), names)

    def __getattr__(self, name: str) -> Any:
        summary = self.__dict__.get("summary", {})
        if name in summary:
            return summary[name]
        raise AttributeError(name)

    def statuses_as_enum(self) -> list[Status]:
        """Each step's status as a :class:`Status`."""
        return [Status(s) for s in self.status]

    def phase_svg(self) -> str:
        """The project's phase-plane figure of this run (SVG): the safe set,
        the certified sets, the route and the predicted plans."""
        return self._inner.phase_svg()

    def timeseries_svg(self) -> str:
        """The project's time series of this run (SVG): inputs, safe-set
        margin and the set functions over time in seconds."""
        return self._inner.timeseries_svg()

    def _repr_svg_(self) -> str:
        return self.phase_svg()

    def save_svg(self, path: "os.PathLike[str] | str", figure: str = "phase") -> None:
        """Writes ``figure`` (``phase`` or ``timeseries``) to ``path``."""
        svg = {"phase": self.phase_svg, "timeseries": self.timeseries_svg}[figure]()
        with open(path, "w", encoding="utf-8") as f:
            f.write(svg)

    def plot(self, path: "os.PathLike[str] | str | None" = None, states: Optional[list[str]] = None):
        """A matplotlib figure of the run: states, inputs and the least
        safe-set margin over time (seconds), the steps whose input was not
        certified shaded. Saved to ``path`` when given. Needs matplotlib
        (``pip install "./mpcbf-py[plot]"``)."""
        import matplotlib

        if path is not None and matplotlib.get_backend().lower() not in ("agg", "svg", "pdf"):
            matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        from matplotlib.patches import Patch

        fig, axes = plt.subplots(3, 1, sharex=True, figsize=(8, 7), constrained_layout=True)
        unit = f"time t (s), dt = {self.dt:g} s" if self.dt else "step k"
        names = states or self.state_names
        for i in range(self.x.shape[1]):
            axes[0].plot(self.t, self.x[:, i], label=names[i] if i < len(names) else f"x{i}")
        axes[0].set_ylabel("state")
        for i in range(self.u.shape[1]):
            label = self.input_names[i] if i < len(self.input_names) else f"u{i}"
            axes[1].step(self.t[:-1], self.u[:, i], where="post", label=label)
        axes[1].set_ylabel("input")
        axes[2].plot(self.t[1:], self.margin, color="C0", label="margin")
        axes[2].axhline(0.0, color="C3", linestyle="--", linewidth=1, label="unsafe below")
        axes[2].set_ylabel("least safe-set margin")
        axes[2].set_xlabel(unit)
        # One band per run of consecutive uncertified steps.
        bad = np.flatnonzero(~self.certified)
        if bad.size:
            breaks = np.flatnonzero(np.diff(bad) > 1)
            for a, b in zip(np.r_[bad[0], bad[breaks + 1]], np.r_[bad[breaks], bad[-1]]):
                for ax in axes:
                    ax.axvspan(self.t[a], self.t[b + 1], color="C3", alpha=0.12, linewidth=0, zorder=0)
        shade = [Patch(color="C3", alpha=0.12, label="input not certified")] if bad.size else []
        for ax in axes:
            handles, _ = ax.get_legend_handles_labels()
            ax.legend(handles=handles + shade, loc="best", fontsize="small")
        s = self.summary
        fig.suptitle(f"{self.system}: {s['controller']} from {s['start']}")
        if path is not None:
            fig.savefig(path)
        return fig

    def __repr__(self) -> str:
        s = self.summary
        return (
            f"<mpcbf.SimResult {s['controller']} from {s['start']}: {s['steps']} steps, "
            f"{s['violations']} violations, goal reached at {s['goal_reached_at']}>"
        )


class Comparison:
    """Every controller on every scenario (``Compiled.compare``)."""

    def __init__(self, table: dict, runs: list[SimResult], compiled) -> None:
        self.table = table
        """The comparison as ``mpcbf-gen compare --json`` prints it."""
        self.runs = runs
        """Every run, in the table's order."""
        self._compiled = compiled

    def run(self, start: str, controller: str) -> SimResult:
        """The run of ``controller`` from the scenario ``start``."""
        for r in self.runs:
            if r.summary["start"] == start and r.summary["controller"] == controller:
                return r
        raise KeyError((start, controller))

    def phase_svg(self, start: str) -> str:
        """Every controller's run from ``start`` in one phase plane (SVG)."""
        runs = [r for r in self.runs if r.summary["start"] == start]
        return self._compiled.phase_svg(runs, f"{self._compiled.name}: {start}")


@dataclass(frozen=True)
class Roa:
    """The region-of-attraction map (``Compiled.roa``)."""

    grid: int
    """Points per axis."""
    x: np.ndarray
    """The first state's grid values (``grid``)."""
    y: np.ndarray
    """The second state's grid values (``grid``)."""
    outcomes: dict[str, np.ndarray]
    """Per controller, a (grid, grid) array of ``reached``, ``safe``,
    ``violated`` or ``unsafe_start``, indexed ``[iy, ix]``."""
    counts: dict[str, dict[str, int]]
    """Per controller: ``reached``, ``safe``, ``violated``, ``unsafe_starts``."""
    report: dict
    """The map as ``mpcbf-gen roa --json`` prints it."""

    @staticmethod
    def _of(d: dict) -> "Roa":
        g = d["grid"]
        (x0, x1), (y0, y1) = d["bounds"][0], d["bounds"][1] if len(d["bounds"]) > 1 else (0.0, 0.0)
        outcomes = {r["controller"]: np.asarray(r["cells"], dtype=str).reshape(g, g) for r in d["controllers"]}
        counts = {
            r["controller"]: {k: r[k] for k in ("reached", "safe", "violated", "unsafe_starts")}
            for r in d["controllers"]
        }
        return Roa(g, np.linspace(x0, x1, g), np.linspace(y0, y1, g), outcomes, counts, d)


@dataclass(frozen=True)
class MonteCarlo:
    """MPCBF from random safe starts (``Compiled.montecarlo``): the tallies
    of ``mpcbf-gen montecarlo --json`` as :attr:`report` and attributes, and
    every step's solve time."""

    report: dict
    """The tallies as the CLI's JSON."""
    times_us: np.ndarray
    """The controller's wall time of every step of every run, µs (the
    report's ``solve_us`` holds their percentiles)."""

    @staticmethod
    def _of(d: dict, times: list[float]) -> "MonteCarlo":
        return MonteCarlo(d, np.asarray(times, dtype=float))

    def __getattr__(self, name: str) -> Any:
        report = self.__dict__.get("report", {})
        if name in report:
            return report[name]
        raise AttributeError(name)
