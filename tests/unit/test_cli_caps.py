"""Every size-like option has one documented cap, checked before any work.

Issue 17 item 15 (CLI part): ``albedo --samples 1e12`` (days of work) was
accepted while ``render`` capped spp. Each case here must be refused at once
(the test would otherwise run for hours) with a message naming the cap and
the reason, and each cap must be listed in its verb's ``--help``.
"""

from __future__ import annotations

import pytest
from cli_scenes import small_scene

from radiometry import cli

BIG_CAMERA = small_scene(size="width = 4096\nheight = 4096", light='type = "dome"')


def _cap_text(verb, option):
    limit, why = cli.CAPS[verb][option]
    return f"{option} = ", f"exceeds the cap of {limit:,} for `radiometry {verb}` ({why})"


@pytest.mark.parametrize("verb", sorted(cli.CAPS))
def test_every_cap_is_listed_in_its_verbs_help(verb, capsys):
    with pytest.raises(SystemExit):
        cli.main([verb, "--help"])
    text = " ".join(capsys.readouterr().out.split())
    for option, (limit, why) in cli.CAPS[verb].items():
        assert f"{option} <= {limit:,}: {' '.join(why.split())}" in text


@pytest.mark.parametrize("argv, verb, option", [
    (["albedo", "ggx", "--theta", "0", "--samples", "1e12"], "albedo", "--samples"),
    (["probe", "s.toml", "--at", "0,0,0", "--normal", "0,0,1", "--samples", "2e9"], "probe", "--samples"),
    (["render", "big.toml", "--out", "x.npy", "--spp", "300"], "render", "camera samples"),
    (["gonio", "lambert", "--grid", "theta_o=0:80:3000", "--grid", "phi_o=0:350:3000", "--out", "g.csv"],
     "gonio", "grid rows"),
    (["fit", "m.csv", "--model", "lambert", "--walkers", "4000", "--steps", "100000", "--out", "o"],
     "fit", "walkers x steps"),
])
def test_a_size_past_its_cap_is_refused_up_front(argv, verb, option, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "big.toml").write_text(BIG_CAMERA)
    (tmp_path / "s.toml").write_text(BIG_CAMERA)
    (tmp_path / "m.csv").write_text("theta_o,phi_o,theta_i,phi_i,f_r\n0,0,0,0,0.3\n")
    assert cli.main(argv) == 2
    err = capsys.readouterr().err
    lead, tail = _cap_text(verb, option)
    assert err.count("\n") == 1 and err.startswith(f"radiometry {verb}: error: {lead}") and tail in err
    assert not list(tmp_path.glob("x.npy")) and not list(tmp_path.glob("g.csv")) and not (tmp_path / "o").exists()


@pytest.mark.parametrize("argv, flag", [
    (["render", "s.toml", "--out", "x.npy", "--spp", str((1 << 20) + 1)], "--spp"),
    (["render", "s.toml", "--out", "x.npy", "--threads", "257"], "--threads"),
    (["fit", "m.csv", "--model", "lambert", "--walkers", "4097", "--out", "o"], "--walkers"),
    (["fit", "m.csv", "--model", "lambert", "--steps", "1000001", "--out", "o"], "--steps"),
    (["run", "lobes", "--jobs", "257"], "--jobs"),
    (["report", "--jobs", "257"], "--jobs"),
])
def test_a_count_past_its_cap_is_an_argument_error(argv, flag, capsys):
    verb = argv[0]
    limit, why = cli.CAPS[verb][flag]
    with pytest.raises(SystemExit) as info:
        cli.build_parser().parse_args(argv)
    err = " ".join(capsys.readouterr().err.split())
    assert info.value.code == 2
    assert f"argument {flag}: must be an integer in [1, {limit:,}] ({why})" in err


def test_one_axis_past_its_cap(capsys):
    limit, _ = cli.CAPS["gonio"]["--grid COUNT"]
    assert cli.main(["gonio", "lambert", "--grid", f"theta_o=0:80:{limit + 1}", "--out", "g.csv"]) == 2
    assert f"--grid theta_o: {limit + 1:,} values exceed the cap of {limit:,}" in capsys.readouterr().err


def test_at_the_cap_is_accepted():
    limit, _ = cli.CAPS["albedo"]["--samples"]
    assert cli._parse_count(str(limit), "--samples", 2, "albedo") == limit
    assert cli._parse_count("4.294967296e9", "--samples", 2, "albedo") == limit
    assert cli.main(["albedo", "lambert", "--theta", "0", "--samples", str(limit + 1)]) == 2
