"""Repeated flags accumulate or are refused; negative vectors are values, not flags.

Issue 17 items 2 and 10: ``--fit alpha_x --fit alpha_y`` kept only the last
``--fit`` (the README's fit command fitted one parameter), any single-valued
flag given twice silently kept the last value, and ``--normal -0.6,0,-0.8``
was taken for a flag. The flags are enumerated from the parser itself, so a
new option is covered when it is added.
"""

from __future__ import annotations

import argparse
import json

import pytest

from radiometry import cli

# The flags that may be given several times, and the one name each occurrence carries.
ACCUMULATING = {"--param", "--fix", "--grid", "--fit"}


def _verb_parsers():
    parser = cli.build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return sub.choices


def _options():
    """``(verb, flag, action)`` for every option of every verb but --help."""
    for verb, p in _verb_parsers().items():
        for action in p._actions:
            if action.option_strings and not isinstance(action, argparse._HelpAction):
                yield verb, action.option_strings[0], action


def _value(action) -> list[str]:
    """One valid value for ``action`` (none for a switch)."""
    if action.nargs == 0:
        return []
    if action.choices:
        return [str(next(iter(action.choices)))]
    return ["1"]


def _exit(argv, capsys) -> tuple[int, str]:
    with pytest.raises(SystemExit) as info:
        cli.build_parser().parse_args(argv)
    return info.value.code, capsys.readouterr().err


def test_every_option_either_accumulates_or_is_single():
    for verb, flag, action in _options():
        if flag in ACCUMULATING:
            assert isinstance(action, (argparse._AppendAction, argparse._ExtendAction)), (verb, flag)
        else:
            assert isinstance(action, cli._GivenOnce), (verb, flag, type(action).__name__)


@pytest.mark.parametrize("verb, flag, action",
                         [o for o in _options() if o[1] not in ACCUMULATING], ids=lambda o: str(o))
def test_a_single_flag_given_twice_is_an_error_naming_it(verb, flag, action, capsys):
    code, err = _exit([verb, flag, *_value(action), flag, *_value(action)], capsys)
    assert code == 2
    assert f"argument {flag}" in err and "given more than once" in err


def test_fit_accumulates_over_repeated_flags():
    args = cli.build_parser().parse_args(
        ["fit", "d.csv", "--model", "ggx", "--fit", "alpha_x", "--fit", "alpha_y", "F0", "--out", "o"])
    assert args.fit == ["alpha_x", "alpha_y", "F0"]


def test_param_fix_grid_accumulate():
    args = cli.build_parser().parse_args(
        ["gonio", "ggx", "--param", "alpha_x=0.1", "--param", "alpha_y=0.3", "--grid", "theta_i=10,20",
         "--grid", "phi_o=0:90:2", "--out", "x.csv"])
    assert cli.parse_params(args.param) == {"alpha_x": 0.1, "alpha_y": 0.3}
    assert cli._parse_grid(args.grid) == {"theta_i": [10.0, 20.0], "phi_o": [0.0, 90.0]}


@pytest.mark.parametrize("argv, text", [
    (["albedo", "ggx", "--theta", "0", "--param", "alpha_x=0.1", "--param", "alpha_x=0.2"],
     "--param alpha_x is given twice"),
    (["check", "ward", "--param", "variant=duer", "--param", "variant=gm"], "--param variant is given twice"),
    (["gonio", "ggx", "--grid", "theta_i=10", "--grid", "theta_i=20", "--out", "x.csv"],
     "--grid theta_i is given twice"),
    (["fit", "m.csv", "--model", "ggx", "--fit", "alpha_x", "--fit", "alpha_x", "--out", "o"],
     "--fit alpha_x is given twice"),
    (["fit", "m.csv", "--model", "ggx", "--fix", "F0=0.04", "--fix", "F0=0.05", "--out", "o"],
     "--fix F0 is given twice"),
])
def test_one_name_given_twice_is_an_error(argv, text, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "m.csv").write_text("theta_o,phi_o,theta_i,phi_i,f_r\n0,0,0,0,0.3\n")
    assert cli.main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and text in err


@pytest.mark.parametrize("flag", ["--at", "--normal", "--wo"])
@pytest.mark.parametrize("value", ["-0.6,0,-0.8", "-1,-2,-3", "-.5,1e-3,-2E+2", "-1e-3,0,1"])
def test_negative_vectors_are_values(flag, value):
    options = {"--at": "0,0,0", "--normal": "0,0,1", flag: value}
    args = cli.build_parser().parse_args(["probe", "s.toml", *(x for kv in options.items() for x in kv)])
    assert getattr(args, flag[2:]) == value
    assert cli.parse_vector(value, flag) == tuple(float(v) for v in value.split(","))


def test_negative_numbers_reach_their_checks(capsys):
    # -1e1 was "expected one argument"; now it is a value, and the range check names it.
    assert cli.build_parser().parse_args(["albedo", "ggx", "--theta", "0", "--phi", "-1e1"]).phi == "-1e1"
    assert cli.main(["albedo", "ggx", "--theta", "-1e-3"]) == 2
    assert "--theta must be in [0, 90] degrees, got -1e-3" in capsys.readouterr().err


def test_probe_with_a_negative_normal_end_to_end(tmp_path, capsys):
    scene = tmp_path / "s.toml"
    scene.write_text('[materials.white]\nbrdf = "lambert"\nkd = 0.5\n\n[[lights]]\ntype = "directional"\n'
                     'direction = [-0.6, 0, -0.8]\n')
    code = cli.main(["probe", str(scene), "--at", "-1,-2,-3", "--normal", "-0.6,0,-0.8", "--json"])
    out = capsys.readouterr().out
    assert code == 0
    data = json.loads(out)
    assert data["inputs"]["normal"] == [-0.6, 0.0, -0.8] and data["inputs"]["at"] == [-1.0, -2.0, -3.0]
    # Lambert kd 0.5 lit head-on by irradiance 1: L = kd / pi, exactly.
    assert data["radiance"] == pytest.approx([0.5 / 3.141592653589793] * 3, rel=1e-12)


def test_readme_fit_command_fits_both_parameters(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert cli.main(["gonio", "ggx", "--param", "alpha_x=0.1", "--param", "alpha_y=0.3",
                     "--grid", "theta_i=30,60", "--grid", "theta_o=0:60:7", "--out", "data.csv"]) == 0
    capsys.readouterr()
    assert cli.main(["fit", "data.csv", "--model", "ggx", "--fit", "alpha_x", "--fit", "alpha_y",
                     "--walkers", "8", "--steps", "60", "--out", "fit", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["fit"] == ["alpha_x", "alpha_y"]
    assert set(data["summary"]) >= {"alpha_x", "alpha_y"}
    assert json.loads((tmp_path / "fit" / "fit.json").read_text())["fit"] == ["alpha_x", "alpha_y"]
