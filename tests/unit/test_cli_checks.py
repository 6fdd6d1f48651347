"""The `radiometry albedo` and `radiometry check` verbs, run through radiometry.cli.main."""

import json
from dataclasses import dataclass

import numpy as np
import pytest

from radiometry.brdfs import BRDF, MODELS, Flags
from radiometry.brdfs.base import make_sample
from radiometry.cli import main
from radiometry.warps import square_to_cosine_hemisphere


@dataclass(frozen=True, eq=False)
class CosineSamplesUniformPdf(BRDF):
    """A white Lambert claiming everything, whose sampler contradicts its pdf."""

    name = "test-cli-broken"

    @property
    def flags(self):
        return Flags.DIFFUSE | Flags.RECIPROCAL | Flags.ENERGY_CONSERVING

    def eval(self, wo, wi):
        return np.where((wo[..., 2] > 0) & (wi[..., 2] > 0), 1.0 / np.pi, 0.0)

    def pdf(self, wo, wi):
        return np.where((wo[..., 2] > 0) & (wi[..., 2] > 0), 0.5 / np.pi, 0.0)

    def sample(self, wo, u):
        wi = square_to_cosine_hemisphere(u[..., 1:3])
        wo = np.broadcast_to(wo, wi.shape)
        return make_sample(wi, self.eval(wo, wi), self.pdf(wo, wi), wi[..., 2])


def _run(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_albedo_json_ggx_at_unit_roughness_has_a_small_stderr(capsys):
    code, out, err = _run(capsys, "albedo", "ggx", "--param", "alpha_x=1", "--param", "alpha_y=1",
                          "--theta", "0", "--samples", "1000000", "--json")
    assert code == 0
    data = json.loads(out)
    assert set(data) == {"albedo", "stderr", "samples", "notes"} and data["notes"] == []
    assert data["stderr"] < 1e-3 and data["samples"] == 1_000_000
    assert 0.2 < data["albedo"] < 0.4


def test_albedo_text_and_rgb(capsys):
    code, out, _ = _run(capsys, "albedo", "lambert", "--param", "kd=0.9,0.5,0.1", "--theta", "30",
                        "--estimator", "cosine", "--samples", "4096")
    assert code == 0 and out.count("±") == 3 and "cosine estimator" in out
    code, out, _ = _run(capsys, "albedo", "lambert", "--param", "kd=0.9,0.5,0.1", "--theta", "30",
                        "--samples", "4096", "--json")
    assert json.loads(out)["albedo"] == pytest.approx([0.9, 0.5, 0.1], rel=1e-12)


def test_albedo_options_and_incident_side(capsys):
    args = ("albedo", "phong", "--param", "kd=0", "--param", "ks=1", "--theta", "89.9", "--samples", "1e5", "--json")
    _, out, _ = _run(capsys, *args)
    furnace = json.loads(out)
    _, out, _ = _run(capsys, *args, "--incident")
    reflectance = json.loads(out)
    # The classic Phong lobe's 1/cos θi: bounded white-furnace albedo, unbounded reflectance.
    assert furnace["albedo"] < 1.0 < reflectance["albedo"]
    code, out, _ = _run(capsys, "albedo", "ggx", "--theta", "45", "--phi", "30", "--samples", "4096",
                        "--sampler", "sobol", "--seed", "3", "--json")
    assert code == 0 and json.loads(out)["samples"] == 4096


def test_albedo_of_the_mirror_is_exact(capsys):
    code, out, _ = _run(capsys, "albedo", "mirror", "--param", "ks=0.5", "--theta", "60")
    assert code == 0 and "exact" in out and "0.5 ± 0" in out


@pytest.mark.parametrize("argv, message", [
    (["albedo", "nope", "--theta", "0"], "unknown BRDF 'nope'"),
    (["albedo", "ggx", "--param", "beta=1", "--theta", "0"], "unknown parameter 'beta'"),
    (["albedo", "ggx", "--param", "alpha_x=2", "--theta", "0"], "alpha_x must be in [0.0001, 1], got 2"),
    (["albedo", "ggx", "--param", "alpha_x", "--theta", "0"], "--param takes NAME=VALUE"),
    (["albedo", "ggx", "--theta", "95"], "--theta must be in [0, 90] degrees, got 95"),
    (["albedo", "ggx", "--theta", "-1"], "--theta must be in [0, 90] degrees"),
    (["albedo", "ggx", "--theta", "abc"], "--theta must be a number"),
    (["albedo", "ggx", "--theta", "nan"], "--theta must be finite"),
    (["albedo", "ggx", "--theta", "0", "--samples", "many"], "--samples must be a number"),
    (["albedo", "ggx", "--theta", "0", "--samples", "1"], "--samples must be an integer >= 2"),
    (["albedo", "ggx", "--theta", "0", "--samples", "2.5"], "--samples must be an integer >= 2"),
    (["albedo", "ggx", "--theta", "0", "--estimator", "mis"], "estimator must be one of brdf, uniform, cosine"),
    (["albedo", "ggx", "--theta", "0", "--sampler", "halton"], "sampler must be one of"),
    (["check", "nope"], "unknown BRDF 'nope'"),
    (["check", "phong-normalized", "--param", "kd=0.8", "--param", "ks=0.8"], "kd + ks must be <= 1"),
])
def test_bad_input_is_one_line_and_exit_2(capsys, argv, message):
    code, out, err = _run(capsys, *argv)
    assert code == 2 and out == ""
    assert err.count("\n") == 1 and message in err and "Traceback" not in err


def test_check_table_and_exit_code_for_a_conserving_model(capsys):
    code, out, _ = _run(capsys, "check", "lambert")
    assert code == 0
    lines = out.splitlines()
    cells = [[c.strip() for c in line.split(" | ")] for line in lines[:-1]]
    assert cells[0] == ["property", "claimed", "measured", "verdict"]
    assert ["reciprocity", "yes"] == cells[[c[0] for c in cells].index("reciprocity")][:2]
    assert all(c[3] in ("pass", "n/a") for c in cells[1:])
    assert "0 claimed properties fail" in lines[-1]


def test_check_unclaimed_violations_exit_0(capsys):
    code, out, _ = _run(capsys, "check", "phong", "--json")
    assert code == 0
    data = json.loads(out)
    verdicts = {row["property"]: row["verdict"] for row in data["rows"]}
    assert verdicts["reciprocity"] == "violation found" and verdicts["energy conservation"] == "violation found"
    assert data["failed"] == [] and set(data["violations_found"]) == {"reciprocity", "energy conservation"}


def test_check_claimed_failure_exits_1_and_leaves_figures(capsys, monkeypatch, tmp_path):
    monkeypatch.setitem(MODELS, CosineSamplesUniformPdf.name, CosineSamplesUniformPdf)
    code, out, _ = _run(capsys, "check", CosineSamplesUniformPdf.name, "--figures", str(tmp_path))
    assert code == 1
    assert any(line.startswith("sampler chi2") and line.endswith("| fail") for line in out.splitlines())
    assert list(tmp_path.glob("*chi2*.png"))


def test_check_mirror_json_has_no_nan(capsys):
    code, out, _ = _run(capsys, "check", "mirror", "--param", "ks=0.9", "--json")
    assert code == 0
    data = json.loads(out)
    assert data["params"] == {"ks": 0.9}
    assert {row["verdict"] for row in data["rows"]} <= {"pass", "n/a"}
