"""mpcbf: guaranteed-safe model predictive control from a declarative spec.

The design loop in Python, over the same compiler, runtime and lab as the
``mpcbf-gen`` command line::

    import mpcbf

    spec = mpcbf.load("specs/linear2d.mpcbf")      # check: SpecError if bad
    compiled = spec.certify()                       # or spec.synthesize()
    run = compiled.simulate(x0=[0.75, -0.25], steps=300)
    run.x, run.u, run.t, run.margin                 # numpy arrays
    run.plot()                                      # matplotlib, optional
    compiled.generate("linear2d-controller", c_api=True)

Every certificate a :class:`Compiled` holds passed the compiler's
independent verification; a controller applies only verified plans or the
Theorem 1 fallback, and its :class:`Status` says which. docs/python.md lists
the API.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Callable, Optional, Union

from . import _mpcbf
from ._controller import Controller, Plan, Status
from ._results import Comparison, MonteCarlo, Roa, SetInfo, SimResult
from . import errors
from .errors import (
    ArgumentError,
    CertificateError,
    Diagnostic,
    GenerateError,
    MpcbfError,
    MpcbfIOError,
    PlantError,
    SettingsError,
    SpecError,
    SynthesisError,
)
from ._progress import Progress, progress_printer

__version__: str = _mpcbf.__version__

PathLike = Union[str, "os.PathLike[str]"]


def load(path: PathLike) -> "Spec":
    """Reads and validates a spec file, with every check ``mpcbf-gen check``
    runs. Raises :class:`SpecError` (with the CLI's codes, lines, columns and
    hints) or :class:`MpcbfIOError`."""
    return Spec(_mpcbf.load(os.fspath(path)), Path(path).name)


def loads(text: str, name: str = "<string>") -> "Spec":
    """Validates a spec held in a string; ``name`` stands for the file in
    diagnostics. Such a spec has no certificate beside it: use
    :meth:`Spec.synthesize`."""
    return Spec(_mpcbf.loads(text, name), name)


class Spec:
    """A validated spec: its summary, its problem model, and the two ways to
    a verified certificate."""

    def __init__(self, inner: "_mpcbf._Spec", label: str) -> None:
        self._inner = inner
        self._label = label
        self.states, self.inputs, self.fixed_points = inner.names()

    @property
    def name(self) -> str:
        """The system's name."""
        return self._inner.name

    @property
    def path(self) -> Optional[Path]:
        """The file it was read from (``None`` for :func:`loads`)."""
        p = self._inner.path
        return None if p is None else Path(p)

    @property
    def certificate_path(self) -> Optional[Path]:
        """Where its certificate lives, beside the file."""
        p = self._inner.certificate_path
        return None if p is None else Path(p)

    @property
    def summary(self) -> str:
        """``mpcbf-gen check``'s summary: dynamics and the discrete map, the
        safe set, inputs, fixed points, the sampling gap, costs."""
        return self._inner.summary

    @property
    def model(self) -> dict:
        """The validated problem as a dict (docs/json-model.md)."""
        import json

        return json.loads(self._inner.model_json())

    def synthesize(
        self,
        fresh: bool = False,
        progress: Union[bool, Progress] = True,
        feedback_degree: int = 0,
        search_seconds: float = 30.0,
    ) -> "Compiled":
        """Synthesizes and verifies one invariant set per fixed point, then
        routes the island graph (``mpcbf-gen synth``). A certificate beside
        the file whose spec hash matches is reused (verified only) unless
        ``fresh``. ``progress`` is ``True`` (print to stderr), ``False``, or
        a callable ``progress(done, total)``. Runs without the GIL; Ctrl-C
        raises ``KeyboardInterrupt``. Raises :class:`SynthesisError` (located
        like a spec error) or :class:`CertificateError`. ``search_seconds``
        caps the search for the largest disturbance a failed robust point
        passes (E1004), as ``mpcbf-gen synth --search-seconds`` does."""
        hook = progress_printer("synthesizing", progress)
        inner = self._inner.synthesize(fresh, feedback_degree, hook, float(search_seconds))
        return Compiled(inner, self.certificate_path, self._label)

    def certify(self) -> "Compiled":
        """The committed certificate beside the file, verified without the
        solver; never synthesizes. Raises :class:`CertificateError` when it
        is missing, stale or fails verification."""
        return Compiled(self._inner.certify(), self.certificate_path, self._label)

    def __repr__(self) -> str:
        where = f" from {self.path}" if self.path else ""
        return f"<mpcbf.Spec {self.name}{where}: {len(self.states)} states, {len(self.inputs)} inputs, {len(self.fixed_points)} fixed points>"


def _options(**kw: object) -> dict:
    """The simulation options, without the ones left at ``None``."""
    return {k: v for k, v in kw.items() if v is not None}


class Compiled:
    """A spec with its verified certificate, lowered and routed: what the
    generated controller is made of and what the lab runs."""

    def __init__(
        self, inner: "_mpcbf._Compiled", certificate_path: Optional[Path] = None, label: str = ""
    ) -> None:
        self._inner = inner
        self._certificate_path = certificate_path
        self._label = label or f"{inner.name}.mpcbf"
        self.states, self.inputs = inner.names()
        self._names = (inner.name, self.states, self.inputs)

    @property
    def name(self) -> str:
        """The system's name."""
        return self._inner.name

    @property
    def provenance(self) -> str:
        """``"reused"`` (a committed certificate, verified) or
        ``"synthesized"``."""
        return self._inner.provenance

    @property
    def summary(self) -> str:
        """``mpcbf-gen synth``'s summary of the sets and the island graph."""
        return self._inner.summary

    @property
    def certificate(self) -> dict:
        """The certificate as a dict (docs/certificate.md)."""
        import json

        return json.loads(self._inner.certificate_json())

    @property
    def sets(self) -> list[SetInfo]:
        """The invariant sets, in certificate order."""
        import json

        return [SetInfo._of(s) for s in json.loads(self._inner.sets_json())]

    @property
    def graph(self) -> dict:
        """The island graph: edges, routes and arrival data."""
        import json

        return json.loads(self._inner.graph_json())

    @property
    def tube(self) -> Optional[dict]:
        """The tube of a spec with a disturbance or ``plant = continuous``
        (``None`` without): ``half_width`` (the box ``m``), ``gain``
        (``K_t``), ``error_boxes`` (``ē_k``, k = 0..N) and the stage
        tightenings ``safe``, ``inputs`` and ``rows``, as numpy arrays."""
        import json

        import numpy as np

        t = self._inner.tube_json()
        if t is None:
            return None
        return {k: np.asarray(v, dtype=float) for k, v in json.loads(t).items()}

    @property
    def sampling_gap(self) -> Optional[dict]:
        """The proven gap between the model and the sampled continuous plant
        (``None`` for discrete-time dynamics): ``states`` (the box it holds
        on), ``dt``, ``step`` and ``between`` per state, ``model_gap`` (what
        joins the disturbance box) and ``covered`` (whether the certificate
        covers the continuous plant, ``plant = continuous``)."""
        import json

        g = self._inner.sampling_gap_json()
        return None if g is None else json.loads(g)

    def write_certificate(self, path: Optional[PathLike] = None) -> Path:
        """Writes the certificate (default: beside the spec, as
        ``mpcbf-gen synth --write`` does) and returns its path. The file is
        rewritten only when its bytes change."""
        if path is None:
            if self._certificate_path is None:
                raise ArgumentError(
                    code="argument",
                    message="a spec loaded from a string has no file to put the certificate beside; give a path",
                )
            path = self._certificate_path
        self._inner.write_certificate(os.fspath(path))
        return Path(path)

    def controller(self, **settings: Union[int, float, bool]) -> Controller:
        """A controller over this spec: the runtime's controller, the code a
        generated crate runs, on the interpreted model. ``settings`` take
        the C API's names and ranges (``max_iter``, ``tol``, ``gap_tol``,
        ``scp_iters``, ``safe_margin``, ``terminal_margin``,
        ``filter_regularization``, ...); :class:`SettingsError` when out of
        range."""
        return Controller(self._inner.controller(settings), self.states, self.inputs)

    def simulate(
        self,
        x0=None,
        steps: Optional[int] = None,
        controller: str = "mpcbf",
        plant: str = "model",
        disturbance: Union[float, str, None] = None,
        draw: str = "uniform",
        seed: int = 1,
        *,
        scenario: Optional[str] = None,
        mode: Optional[str] = None,
        u_ref=None,
        substeps: int = 20,
        goal_tol: float = 0.05,
        long_horizon: int = 100,
        route: bool = True,
        follow: bool = True,
    ) -> SimResult:
        """One closed loop, as ``mpcbf-gen simulate`` runs it.

        Starts at ``x0``, or at the scenario named ``scenario``, or else at
        the spec's first scenario (with its mode, reference and steps;
        ``steps``, ``mode`` and ``u_ref`` override them). ``controller`` is
        ``mpcbf``, ``filter``, ``classic``, ``classic-long``, ``cbf`` or
        ``mpcbf-nominal``; ``plant`` is ``model`` (the certified discrete map)
        or ``continuous`` (the spec's field by RK4, ``substeps`` per
        sample); ``disturbance`` is a bound ``d`` (uniform in ``[-d, d]``
        per state and step) or ``"spec"`` (the declared box), drawn by
        ``draw`` (``uniform``, ``vertex``, ``adversarial``) from ``seed``.
        """
        opts = _options(
            x0=None if x0 is None else [float(v) for v in x0],
            steps=steps,
            controller=controller,
            plant=plant,
            disturbance=disturbance,
            draw=draw,
            seed=seed,
            scenario=scenario,
            mode=mode,
            u_ref=None if u_ref is None else [float(v) for v in u_ref],
            substeps=substeps,
            goal_tol=goal_tol,
            long_horizon=long_horizon,
            route=route,
            follow=follow,
        )
        return SimResult._of(self._inner.simulate(opts), self._names)

    def compare(
        self,
        steps: Optional[int] = None,
        progress: Union[bool, Progress] = False,
        **opts: object,
    ) -> Comparison:
        """Every controller on every scenario (``mpcbf-gen compare``). The
        options are :meth:`simulate`'s shared ones (``plant``,
        ``disturbance``, ``draw``, ``seed``, ``goal_tol``, ``long_horizon``,
        ``route``, ``follow``, ``substeps``)."""
        import json

        hook = progress_printer("comparing", progress)
        table, runs = self._inner.compare(_options(**opts), steps, hook)
        return Comparison(json.loads(table), [SimResult._of(r, self._names) for r in runs], self)

    def roa(
        self,
        grid: int = 21,
        steps: int = 150,
        progress: Union[bool, Progress] = False,
        **opts: object,
    ) -> Roa:
        """The region-of-attraction map (``mpcbf-gen roa``): every controller
        from a ``grid`` × ``grid`` lattice of starts over the first two
        states."""
        import json

        hook = progress_printer("region of attraction", progress)
        return Roa._of(json.loads(self._inner.roa(grid, steps, _options(**opts), hook)))

    def montecarlo(
        self,
        runs: int = 1000,
        seed: int = 1,
        steps: int = 150,
        progress: Union[bool, Progress] = False,
        **opts: object,
    ) -> MonteCarlo:
        """MPCBF from ``runs`` random safe starts (``mpcbf-gen montecarlo``):
        violations, recursive feasibility, goal reach and the solve times."""
        import json

        hook = progress_printer("monte carlo", progress)
        report, times = self._inner.montecarlo(runs, seed, steps, _options(**opts), hook)
        return MonteCarlo._of(json.loads(report), times)

    def generate(
        self,
        out_dir: PathLike,
        c_api: bool = False,
        runtime: str = "vendored",
        force: bool = False,
    ) -> Path:
        """Writes the standalone ``no_std`` controller crate (the CLI's main
        job) into ``out_dir``; ``c_api`` adds the C API (a static library, a
        header and a C example). ``runtime``: ``vendored`` (a copy of the
        runtime inside the crate), ``path:P``, ``version:V`` or ``git:URL``.
        Refuses to overwrite files it did not write unless ``force``."""
        return Path(self._inner.generate(os.fspath(out_dir), c_api, runtime, force, self._label))

    def phase_svg(self, runs: list[SimResult], title: Optional[str] = None) -> str:
        """The phase-plane figure of several runs of this spec, as SVG."""
        return self._inner.phase_svg([r._inner for r in runs], title or f"{self.name}: closed loops")

    def __repr__(self) -> str:
        return f"<mpcbf.Compiled {self.name}: {len(self.sets)} verified sets ({self.provenance})>"


__all__ = [
    "load",
    "loads",
    "Spec",
    "Compiled",
    "Controller",
    "Plan",
    "Status",
    "SimResult",
    "Comparison",
    "Roa",
    "MonteCarlo",
    "SetInfo",
    "Progress",
    *errors.__all__,
]
