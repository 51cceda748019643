"""Shared fixtures: the repository's root, and the CLI the Python package
is held to (``MPCBF_GEN``, else ``cargo run --bin mpcbf-gen``)."""

from __future__ import annotations

import json
import os
import pathlib
import subprocess

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]
SPECS = ROOT / "specs"


def mpcbf_gen(*args: str, check: bool = True) -> subprocess.CompletedProcess:
    """Runs the CLI with ``args``; its stdout and stderr as text."""
    exe = os.environ.get("MPCBF_GEN")
    cmd = [exe] if exe else ["cargo", "run", "-q", "--bin", "mpcbf-gen", "--"]
    return subprocess.run([*cmd, *args], cwd=ROOT, capture_output=True, text=True, check=check)


def mpcbf_gen_json(*args: str):
    """The CLI's JSON output of ``args`` (``--json`` added)."""
    return json.loads(mpcbf_gen(*args, "--json").stdout)


def without_times(v):
    """A report without its wall-clock fields, the only ones that differ
    between two runs of the same loop."""
    if isinstance(v, dict):
        timed = ("solve_time", "solve_us", "steps_over_dt")
        return {k: without_times(x) for k, x in v.items() if k not in timed}
    if isinstance(v, list):
        return [without_times(x) for x in v]
    return v


@pytest.fixture(scope="session")
def linear2d():
    import mpcbf

    return mpcbf.load(SPECS / "linear2d.mpcbf").certify()
