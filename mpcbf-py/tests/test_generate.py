"""Generating the controller crate from Python writes what the CLI writes."""

from __future__ import annotations

import pathlib

import pytest

import mpcbf
from conftest import SPECS, mpcbf_gen


def tree(root: pathlib.Path) -> dict[str, bytes]:
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


def test_generate_with_c_api_equals_the_cli(tmp_path, linear2d):
    ours = linear2d.generate(tmp_path / "py", c_api=True)
    mpcbf_gen("specs/linear2d.mpcbf", "-o", str(tmp_path / "cli"), "--c-api")
    a, b = tree(ours), tree(tmp_path / "cli")
    assert "include/linear2d_controller.h" in a
    assert "Cargo.toml" in a and any(k.startswith("examples/c/") for k in a)
    assert a == b


def test_generate_refuses_foreign_files(tmp_path, linear2d):
    out = tmp_path / "crate"
    out.mkdir()
    (out / "Cargo.toml").write_text("[package]\nname = \"mine\"\n")
    with pytest.raises(mpcbf.GenerateError) as e:
        linear2d.generate(out)
    assert e.value.code == "generate"
    assert (out / "Cargo.toml").read_text().startswith("[package]\nname = \"mine\"")
    linear2d.generate(out, force=True)
    assert "linear2d" in (out / "Cargo.toml").read_text()
