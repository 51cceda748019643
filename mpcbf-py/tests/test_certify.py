"""Certificates: committed ones verify, synthesized ones round-trip through
a file, and a stale, tampered or missing certificate is a typed error."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest

import mpcbf
import re

from conftest import ROOT, SPECS, mpcbf_gen, mpcbf_gen_json


def copy_spec(tmp_path, name="linear2d"):
    shutil.copy(SPECS / f"{name}.mpcbf", tmp_path / f"{name}.mpcbf")
    shutil.copy(SPECS / f"{name}.cert.json", tmp_path / f"{name}.cert.json")
    return tmp_path / f"{name}.mpcbf"


def test_certify_reuses_the_committed_certificate(linear2d):
    assert linear2d.provenance == "reused"
    committed = json.loads((SPECS / "linear2d.cert.json").read_text())
    assert linear2d.certificate == committed
    names = [s.name for s in linear2d.sets]
    assert names == ["lower", "origin", "upper"]
    for s in linear2d.sets:
        # The set is (x − x̄)ᵀP(x − x̄) ≤ 1 with P symmetric positive definite.
        assert np.allclose(s.P, s.P.T, rtol=0, atol=1e-12)
        assert np.all(np.linalg.eigvalsh(s.P) > 0)
        assert s.K.shape == (1, 2)
        assert s.contraction is not None and 0 <= s.contraction[0] < 1
    assert [s.goal for s in linear2d.sets] == [False, False, True]


def test_sets_match_synth_json(linear2d):
    cli = mpcbf_gen_json("synth", "specs/linear2d.mpcbf")
    for s, c in zip(linear2d.sets, cli["sets"]):
        assert s.name == c["fixed_point"]
        assert s.P.tolist() == c["x_inv"]
        assert s.center.tolist() == c["center"]


def test_synthesize_then_certify_round_trips(tmp_path):
    spec_path = copy_spec(tmp_path)
    (tmp_path / "linear2d.cert.json").unlink()
    spec = mpcbf.load(spec_path)
    with pytest.raises(mpcbf.CertificateError) as e:
        spec.certify()
    assert e.value.code == "certificate-missing"
    seen = []
    fresh = spec.synthesize(progress=lambda d, t: seen.append((d, t)))
    assert fresh.provenance == "synthesized"
    # Progress counts fixed points and ends complete.
    assert seen and seen[-1] == (3, 3)
    assert all(a[0] <= b[0] for a, b in zip(seen, seen[1:]))
    written = fresh.write_certificate()
    assert written == tmp_path / "linear2d.cert.json"
    again = mpcbf.load(spec_path).certify()
    assert again.provenance == "reused"
    assert again.certificate == fresh.certificate


def test_synthesize_reuses_a_matching_certificate_unless_fresh(tmp_path):
    spec = mpcbf.load(copy_spec(tmp_path))
    assert spec.synthesize(progress=False).provenance == "reused"
    assert spec.synthesize(fresh=True, progress=False).provenance == "synthesized"


def test_stale_certificate(tmp_path):
    path = copy_spec(tmp_path)
    path.write_text(path.read_text().replace("state_weight    = 10", "state_weight    = 11"))
    with pytest.raises(mpcbf.CertificateError) as e:
        mpcbf.load(path).certify()
    assert e.value.code == "certificate-stale"


def test_tampered_certificate(tmp_path):
    path = copy_spec(tmp_path)
    cert_path = tmp_path / "linear2d.cert.json"
    cert = json.loads(cert_path.read_text())
    # Enlarge the first set tenfold: it cannot stay invariant and safe.
    cert["sets"][0]["x_inv"] = [[v / 10 for v in row] for row in cert["sets"][0]["x_inv"]]
    cert_path.write_text(json.dumps(cert))
    with pytest.raises(mpcbf.CertificateError) as e:
        mpcbf.load(path).certify()
    assert e.value.code == "certificate-tampered"
    assert "fails verification" in e.value.message


def unsynthesizable():
    """The specs of tests/unsynthesizable that validate and fail in synthesis
    (the others fail at `check`), with their expected codes."""
    for p in sorted((ROOT / "tests" / "unsynthesizable").glob("*.mpcbf")):
        code = re.match(r"# expect: (\S+)", p.read_text()).group(1)
        if code.startswith("E10") and code != "E1005":
            yield p, code


@pytest.mark.parametrize("path,code", list(unsynthesizable()), ids=lambda v: getattr(v, "stem", None))
def test_synthesis_failure_is_located(path, code):
    spec = mpcbf.load(path)
    with pytest.raises(mpcbf.SynthesisError) as e:
        spec.synthesize(progress=False)
    err = e.value
    assert err.code == code
    assert err.line >= 1 and err.column >= 1
    # Located as the CLI locates it: `synth`'s stderr, byte for byte.
    cli = mpcbf_gen("synth", str(path), check=False)
    assert cli.returncode == 1
    assert err.rendered == cli.stderr


def test_the_disturbance_search_stops_at_its_limit():
    # E1004's search for the largest box that passes stops after the probe
    # that reaches search_seconds, and says so (0 s: after the 1/64 probe).
    spec = mpcbf.load(ROOT / "tests" / "unsynthesizable" / "disturbance_too_large.mpcbf")
    with pytest.raises(mpcbf.SynthesisError) as e:
        spec.synthesize(progress=False, search_seconds=0)
    assert e.value.code == "E1004"
    assert "the box scaled by 0.016" in e.value.message
    assert "the search stopped at its limit of 0 s" in e.value.message
    with pytest.raises(mpcbf.SynthesisError) as e:
        spec.synthesize(progress=False)
    assert "stopped" not in e.value.message
    with pytest.raises(mpcbf.ArgumentError):
        spec.synthesize(progress=False, search_seconds=-1)


def test_tube_and_sampling_gap():
    robust = mpcbf.load(SPECS / "double_integrator_robust.mpcbf").certify()
    t = robust.tube
    assert t is not None
    n = len(robust.states)
    assert t["half_width"].shape == (n,) and np.all(t["half_width"] > 0)
    # The error boxes grow from zero: ē_0 = 0, ē_{k+1} ≥ ē_k.
    assert np.all(t["error_boxes"][0] == 0)
    assert np.all(np.diff(t["error_boxes"], axis=0) >= 0)
    cont = mpcbf.load(SPECS / "van_der_pol_continuous.mpcbf").certify()
    g = cont.sampling_gap
    assert g["covered"] is True and g["dt"] > 0
    # The gap joins the box: the tube's m is at least the model gap.
    assert np.all(cont.tube["half_width"] >= np.asarray(g["model_gap"]) - 1e-15)
    assert mpcbf.load(SPECS / "linear2d.mpcbf").certify().tube is None
