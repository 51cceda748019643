"""Loading specs: the summary and the model are the CLI's, and every bad
spec raises a typed exception with the CLI's code, line, column and hint."""

from __future__ import annotations

import re

import pytest

import mpcbf
from conftest import ROOT, SPECS, mpcbf_gen, mpcbf_gen_json


def test_names():
    spec = mpcbf.load(SPECS / "linear2d.mpcbf")
    assert spec.name == "linear2d"
    assert spec.states == ["x", "y"] and spec.inputs == ["u"]
    assert spec.fixed_points == ["lower", "origin", "upper"]
    assert spec.certificate_path == SPECS / "linear2d.cert.json"


def test_summary_matches_cli_byte_for_byte(monkeypatch):
    monkeypatch.chdir(ROOT)
    for name in ("linear2d", "van_der_pol_continuous", "double_integrator_robust"):
        cli = mpcbf_gen("check", f"specs/{name}.mpcbf").stdout
        assert mpcbf.load(f"specs/{name}.mpcbf").summary == cli, name


def test_model_is_check_json():
    for name in ("linear2d", "van_der_pol"):
        assert mpcbf.load(SPECS / f"{name}.mpcbf").model == mpcbf_gen_json("check", f"specs/{name}.mpcbf")


def bad_specs():
    for p in sorted((ROOT / "tests" / "bad").glob("*.mpcbf")):
        m = re.match(r"# expect: (.+)", p.read_text(encoding="utf-8", errors="replace"))
        if m:
            yield p, re.split(r"[,\s]+", m.group(1).strip())


@pytest.mark.parametrize("path,code", list(bad_specs()), ids=lambda v: getattr(v, "stem", None))
def test_bad_specs_raise_their_code(path, code):
    with pytest.raises(mpcbf.SpecError) as e:
        mpcbf.load(path)
    err = e.value
    assert err.code == code[0]
    # The header lists each code once, in order of first appearance.
    assert list(dict.fromkeys(d.code for d in err.errors)) == code
    assert err.line >= 1 and err.column >= 1
    # The rendering is the CLI's (stderr of `check`), the file as given.
    cli = mpcbf_gen("check", str(path), check=False)
    assert cli.returncode == 1
    assert err.rendered == cli.stderr
    assert isinstance(err, ValueError)


def test_loads_locates_errors():
    text = (SPECS / "linear2d.mpcbf").read_text().replace("horizon         = 10", "horizon         = 0")
    with pytest.raises(mpcbf.SpecError) as e:
        mpcbf.loads(text, name="mine.mpcbf")
    err = e.value
    line = next(i + 1 for i, l in enumerate(text.splitlines()) if "horizon " in l)
    assert err.line == line
    assert err.file == "mine.mpcbf"
    assert "mine.mpcbf:" in err.rendered
    assert err.code.startswith("E")


def test_missing_file_is_io_error(tmp_path):
    with pytest.raises(mpcbf.MpcbfIOError) as e:
        mpcbf.load(tmp_path / "nope.mpcbf")
    assert e.value.code == "io"
    assert isinstance(e.value, OSError)
