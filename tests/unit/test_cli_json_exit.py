"""What the CLI reports: exit statuses, --json inputs and notes, nothing silently unused.

Issue 17 item 10 and the audit of silent defaults: ``albedo --json`` did not
say what it computed; ``check`` exited 1 for a failed claim and for a bug
alike; ``--exposure`` did nothing for a linear image; ``probe`` without
``--wo`` and a camera looked along the normal without saying so; library
warnings came out as two-line Python warnings and were missing from the
JSON. ``radiometry --help`` must not import the numeric stack.
"""

from __future__ import annotations

import json
import math
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest
from cli_scenes import small_scene

import radiometry
from radiometry import cli

ROOT = Path(radiometry.__file__).resolve().parents[1]  # the code under test, also in subprocesses
README = Path(__file__).resolve().parents[2] / "README.md"

SCENE = small_scene(render="spp = 2\nseed = 5")
NO_CAMERA = '[materials.white]\nbrdf = "lambert"\n\n[[lights]]\ntype = "directional"\ndirection = [0, 0, 1]\n'


def _run(capsys, *argv):
    code = cli.main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


@pytest.fixture
def scenes(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "cam.toml").write_text(SCENE)
    (tmp_path / "nocam.toml").write_text(NO_CAMERA)
    return tmp_path


def test_help_lists_every_exit_status_and_the_readme_says_them(capsys):
    with pytest.raises(SystemExit):
        cli.main(["--help"])
    out = capsys.readouterr().out
    epilog = out[out.index("exit status:"):]
    for code, meaning in cli.EXIT_CODES.items():
        assert re.search(rf"^\s*{code}\s+{re.escape(meaning)}$", epilog, re.M), code
    assert cli.EXIT_CODES[3].startswith("`check`")
    tour = README.read_text()
    sentence = tour[tour.index("Every verb takes `--help`"):].split("\n\n")[0]
    for code in cli.EXIT_CODES:
        if code:
            assert re.search(rf"\b{code}\b", sentence), code


def test_top_level_help_imports_nothing_numeric():
    code = ("import sys\nfrom radiometry.cli import main\ntry:\n    main(['--help'])\nexcept SystemExit:\n    pass\n"
            "heavy = sorted({m.split('.')[0] for m in sys.modules} & {'numpy', 'numba', 'scipy', 'matplotlib', "
            "'trimesh', 'embreex', 'emcee', 'OpenEXR'})\nprint('HEAVY', heavy, file=sys.stderr)\n")
    proc = subprocess.run([sys.executable, "-c", code], env={**os.environ, "PYTHONPATH": str(ROOT)},
                          capture_output=True, text=True, timeout=120)
    assert "exit status:" in proc.stdout
    assert proc.stderr.strip().splitlines()[-1] == "HEAVY []"


def test_albedo_json_names_the_model_parameters_and_angles(capsys):
    code, out, err = _run(capsys, "albedo", "ggx", "--param", "alpha_x=1", "--param", "alpha_y=0.5",
                          "--theta", "60", "--phi", "-30", "--samples", "4096", "--seed", "3", "--json")
    assert code == 0 and err == ""
    data = json.loads(out)
    inputs = data["inputs"]
    assert inputs["model"] == "ggx" and inputs["params"]["alpha_x"] == 1.0 and inputs["params"]["alpha_y"] == 0.5
    assert (inputs["theta"], inputs["phi"], inputs["samples"], inputs["seed"]) == (60.0, -30.0, 4096, 3)
    assert (inputs["estimator"], inputs["sampler"], inputs["incident"]) == ("brdf", "independent", False)
    t, p = math.radians(60), math.radians(-30)
    assert inputs["direction"] == pytest.approx([math.sin(t) * math.cos(p), math.sin(t) * math.sin(p),
                                                 math.cos(t)], abs=1e-15)
    assert data["units"]["theta"] == "deg" and data["units"]["phi"] == "deg"
    assert data["quantity"] == "albedo rho(wo)" and data["notes"] == []


def test_albedo_says_what_it_did_not_use(capsys):
    code, out, err = _run(capsys, "albedo", "mirror", "--theta", "30", "--samples", "4096", "--json")
    assert code == 0
    note = "mirror is a delta lobe: one exact sample; --samples, --estimator, --sampler and --seed are not used"
    assert json.loads(out)["notes"] == [note]
    assert err == f"radiometry albedo: note: {note}\n"
    # Replicated Sobol' sets round the count up: said, not silent.
    code, out, err = _run(capsys, "albedo", "lambert", "--theta", "30", "--samples", "1000",
                          "--sampler", "sobol", "--json")
    data = json.loads(out)
    assert code == 0 and data["samples"] > 1000
    assert data["notes"] == [f"--samples 1000 rounded up to {data['samples']} (whole sobol point sets in every "
                             "replicate)"]


def test_probe_json_records_the_view_direction_and_its_source(scenes, capsys):
    code, out, err = _run(capsys, "probe", "cam.toml", "--at", "0,0,1", "--normal", "0,0,1", "--samples", "1",
                          "--json")
    assert code == 0 and err == ""
    inputs = json.loads(out)["inputs"]
    assert inputs["wo"] == [0.0, 0.0, 3.0] and inputs["wo_from"] == "toward the camera"
    assert (inputs["material"], inputs["seed"], inputs["samples"]) == ("white", 5, 1)
    code, out, err = _run(capsys, "probe", "nocam.toml", "--at", "0,0,0", "--normal", "0,0,1", "--json")
    data = json.loads(out)
    note = "--wo not given and the scene has no [camera]: viewing along the normal"
    assert code == 0 and data["inputs"]["wo_from"] == "along the normal" and note in data["notes"]
    assert f"radiometry probe: note: {note}\n" in err


def test_probe_exact_strategy_says_samples_are_unused(scenes, capsys):
    code, out, err = _run(capsys, "probe", "nocam.toml", "--at", "0,0,0", "--normal", "0,0,1", "--wo", "0,0,1",
                          "--samples", "4096", "--json")
    data = json.loads(out)
    assert code == 0 and data["samples"] == 1
    # The library's note, once: it is both in probe's result and the warning the CLI shows.
    note = f"samples: 1, not 4096: the estimate is exact ({data['estimator']['reason']}), one sample is the answer"
    assert data["notes"] == [note] and err == f"radiometry probe: note: {note}\n"


def test_a_library_warning_is_a_one_line_note_in_the_json(scenes, capsys):
    # A viewer behind the stated normal: probe warns (a Python UserWarning, two lines with file:line).
    code, out, err = _run(capsys, "probe", "nocam.toml", "--at", "0,0,0", "--normal", "0,0,1",
                          "--wo", "0,0,-1", "--samples", "1", "--json")
    assert code == 0
    lines = err.splitlines()
    assert lines == ["radiometry probe: note: probe: wo is behind the stated normal; shading the surface's "
                     "back face (its normal turned toward wo)"]
    assert json.loads(out)["notes"] == [lines[0].removeprefix("radiometry probe: note: ")]


def test_render_json_records_the_settings_used(scenes, capsys):
    code, out, err = _run(capsys, "render", "cam.toml", "--out", "x.npy", "--quiet", "--json")
    assert code == 0
    inputs = json.loads(out)["inputs"]
    assert (inputs["spp"], inputs["seed"], inputs["width"], inputs["height"]) == (2, 5, 8, 6)
    assert inputs["exposure"] is None and inputs["estimator"] == "auto"


@pytest.mark.parametrize("argv, text", [
    (["render", "cam.toml", "--out", "x.npy", "--exposure", "2"],
     "--exposure applies to .png previews only; .npy stores linear radiance as computed"),
    (["gonio", "lambert", "--noise", "none", "--seed", "3", "--out", "g.csv"],
     "--seed is not used with --noise none (nothing is random); drop it"),
    (["gonio", "lambert", "--grid", "theta_i=10:60:1", "--out", "g.csv"],
     "--grid theta_i=10:60:1: one value cannot span 10 to 60; give COUNT >= 2 or START = STOP"),
])
def test_options_that_would_do_nothing_are_errors(scenes, capsys, argv, text):
    code, _, err = _run(capsys, *argv)
    assert code == 2 and err == f"radiometry {argv[0]}: error: {text}\n"
    assert not (scenes / "x.npy").exists() and not (scenes / "g.csv").exists()


def test_gonio_json_records_the_instrument(scenes, capsys):
    code, out, err = _run(capsys, "gonio", "lambert", "--param", "kd=0.4", "--noise", "poisson:2",
                          "--grid", "theta_i=30", "--grid", "phi_i=0", "--grid", "theta_o=0,45", "--grid", "phi_o=0",
                          "--intensity", "3", "--json", "--out", "g.csv")
    assert code == 0 and err == ""
    data = json.loads(out)
    assert data["rows"] == 2 and data["kind"] == "counts"
    inputs = data["inputs"]
    assert inputs["grid"] == {"theta_i": [30.0], "phi_i": [0.0], "theta_o": [0.0, 45.0], "phi_o": [0.0]}
    assert (inputs["noise"], inputs["exposure"], inputs["seed"], inputs["intensity"]) == ("poisson", 2.0, 0, 3.0)
    assert inputs["params"] == {"kd": 0.4} and data["units"]["intensity"] == "W/sr"


def test_check_json_records_its_inputs_and_exit_status(capsys):
    code, out, _ = _run(capsys, "check", "mirror", "--param", "ks=0.9", "--seed", "4", "--json")
    data = json.loads(out)
    assert code == 0 and data["exit_status"] == 0
    assert data["inputs"] == {"model": "mirror", "params": {"ks": 0.9}, "seed": 4, "preset": "quick", "figures": None}
