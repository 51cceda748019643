"""The controller: the runtime's ``Controller``, step by step from Python."""

from __future__ import annotations

import enum
from typing import NamedTuple, Optional

import numpy as np


class Status(enum.Enum):
    """What a control step applied (the runtime's ``Status``)."""

    OPTIMAL = "optimal"
    """A new plan was verified on the exact model and its first input applied."""
    FALLBACK = "fallback"
    """The previous verified plan, shifted with the terminal set's law (Theorem 1)."""
    BACKUP_LAW = "backup_law"
    """No plan, but the state lies in a certified set: its local law."""
    FOLLOWER = "follower"
    """The route follower's own verified plan (the arrival bound)."""
    HORIZON_ONLY = "horizon_only"
    """Terminal sets off (classic MPC): verified over the horizon only."""
    NOT_CERTIFIED = "not_certified"
    """No verified plan: a best-effort input within the bounds; not certified."""
    INVALID_STATE = "invalid_state"
    """The state held NaN or infinity: the plan's next input if there is a
    plan, else the last input held (the middle of the box at first)."""

    @property
    def certified(self) -> bool:
        """Whether the applied input is certified safe: a verified plan, its
        Theorem 1 shift, a set's local law or the follower's verified plan."""
        return self in (Status.OPTIMAL, Status.FALLBACK, Status.BACKUP_LAW, Status.FOLLOWER)


class Plan(NamedTuple):
    """The last verified plan; unpacks as ``states, inputs, set``."""

    states: np.ndarray
    """``x_0 … x_N``, shape (N + 1, nx)."""
    inputs: np.ndarray
    """``u_0 … u_{N−1}``, shape (N, nu)."""
    set: Optional[int]
    """The terminal set ``x_N`` lies in (``None`` for a horizon-only plan)."""


class Controller:
    """An MPCBF controller over a compiled spec (``Compiled.controller``).

    It owns its workspace; use one per thread. Inputs are copied in and out,
    so the arrays passed are never kept.
    """

    def __init__(self, inner, states: list[str], inputs: list[str]) -> None:
        self._inner = inner
        self.states = states
        self.inputs = inputs

    def step(self, x) -> tuple[np.ndarray, Status]:
        """One control step (eq. 9): the input to apply and the status. A
        state with NaN or infinity is not an exception: it gives
        ``Status.INVALID_STATE`` and a bounded input (the plan's next one),
        as on firmware."""
        u, status, _ = self._inner.step([float(v) for v in np.asarray(x, dtype=float).ravel()])
        return np.asarray(u, dtype=float), Status(status)

    def filter(self, x, u_ref) -> tuple[np.ndarray, Status]:
        """One safety-filter step (eq. 10): the input nearest ``u_ref`` whose
        plan verifies, and the status."""
        xs = [float(v) for v in np.asarray(x, dtype=float).ravel()]
        us = [float(v) for v in np.asarray(u_ref, dtype=float).ravel()]
        u, status, _ = self._inner.filter(xs, us)
        return np.asarray(u, dtype=float), Status(status)

    def plan(self) -> Optional[Plan]:
        """The last verified plan, or ``None`` (before the first certified
        step, after a reset, or after a step that kept none)."""
        p = self._inner.plan()
        if p is None:
            return None
        states, inputs, s = p
        return Plan(np.asarray(states, dtype=float), np.asarray(inputs, dtype=float), s)

    @property
    def goals(self) -> list[str]:
        """The goals the controller may be sent to (``mpc.goals``, the
        spec's ``goal`` first)."""
        return self._inner.goals()

    @property
    def goal(self) -> Optional[str]:
        """The goal the controller is sent to."""
        return self._inner.goal()

    def set_goal(self, name: str) -> None:
        """Sends the controller to the goal ``name`` (one of :attr:`goals`):
        from the next step its routes, its arrival bound and its stage costs
        serve that goal; safety does not depend on the goal. An unknown name
        raises ``ArgumentError`` and changes nothing."""
        self._inner.set_goal(name)

    def set_reference(self, x_ref, u_ref) -> None:
        """Makes the stage costs track a reference over the horizon:
        ``x_ref`` of shape (N + 1, nx) and ``u_ref`` of shape (N, nu) (or
        flat). Call it before each step to move it along. Plans still end
        in a certified set and are verified, so the state follows it only as
        far as safety allows; arrival bounds do not apply while it is set. A
        wrong shape or NaN raises ``ArgumentError`` and changes nothing."""
        xs = [float(v) for v in np.asarray(x_ref, dtype=float).ravel()]
        us = [float(v) for v in np.asarray(u_ref, dtype=float).ravel()]
        self._inner.set_reference(xs, us)

    def clear_reference(self) -> None:
        """Goes back to tracking the goal."""
        self._inner.clear_reference()

    def reset(self) -> None:
        """Forgets the plan and the warm starts."""
        self._inner.reset()

    def info(self) -> dict:
        """What the last step did: ``status`` (a :class:`Status` or ``None``
        before the first step), ``fields`` (the status's own: ``set``,
        ``iterations``, ``robust``, ...), ``subproblems`` and ``iterations``
        (the work), ``waypoint`` (the island tracked on the route, ``None``:
        the goal) and ``arrival`` (the route follower's bound on the steps
        left to the goal, within the spec's ``goal_tolerance``, ``None``
        when nothing is proven)."""
        d = self._inner.info()
        if d["status"] is not None:
            d["status"] = Status(d["status"])
        return d
