"""The README's Python session runs as printed, so the front page never
shows a session that does not work."""

from __future__ import annotations

import re

import matplotlib

matplotlib.use("Agg")

from conftest import ROOT  # noqa: E402


def test_readme_session_runs(tmp_path, monkeypatch):
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    section = readme[readme.index("## Python") :]
    code = re.search(r"```python\n(.*?)```", section, re.S).group(1)
    # It reads specs/ relative to the working directory and writes there.
    (tmp_path / "specs").symlink_to(ROOT / "specs")
    monkeypatch.chdir(tmp_path)
    exec(compile(code, "README.md", "exec"), {})
    assert (tmp_path / "start_c.png").stat().st_size > 10_000
    assert (tmp_path / "linear2d-controller" / "include" / "linear2d_controller.h").exists()
