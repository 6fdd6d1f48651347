"""Every verb of the CLI fails cleanly on missing, malformed and contradictory options.

Clean means: a non-zero exit status; on stderr one line ``radiometry VERB:
error: ...`` (argparse's own errors add the usage lines before it, and exit
with SystemExit(2)); no traceback. ``--debug`` before the verb shows the
traceback instead. Most cases run in-process through
``radiometry.cli.main``; a few run ``python -m radiometry.cli`` as a
subprocess to see exactly what a user sees. The verbs come from
``build_parser()``, and every one must have cases here.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
from pathlib import Path

import pytest
from cli_scenes import small_scene

from radiometry import cli

ROOT = Path(__file__).resolve().parents[2]
ENV = {**os.environ, "PYTHONPATH": str(ROOT)}

SCENE = small_scene()
NO_CAMERA = """\
[materials.white]
brdf = "lambert"

[[lights]]
type = "point"
position = [1, 1, 3]
"""
TABLE = "theta_o,phi_o,theta_i,phi_i,f_r\n0,0,0,0,0.3\n10,0,20,0,0.3\n"


def _verbs() -> list[str]:
    sub = next(a for a in cli.build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    return list(sub.choices)


VERBS = _verbs()


@pytest.fixture
def files(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "scene.toml").write_text(SCENE)
    (tmp_path / "nocam.toml").write_text(NO_CAMERA)
    (tmp_path / "bad.toml").write_text("[camera\n")
    (tmp_path / "wrong.toml").write_text(SCENE.replace("width = 8", "width = -8"))
    (tmp_path / "nan.toml").write_text(SCENE.replace("position = [1, 1, 3]", "position = [nan, 1, 3]"))
    (tmp_path / "multi.toml").write_text(SCENE + '\n[[objects]]\nmesh = "nanuv.obj"\nmaterial = "white"\n')
    (tmp_path / "nanuv.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nvt nan 0\nvt 1 0\nvt 0 1\nf 1/1 2/2 3/3\n")
    (tmp_path / "m.csv").write_text(TABLE)
    (tmp_path / "bad.csv").write_text("theta_o,phi_o,theta_i,phi_i,f_r\n0,0,95,0,0.3\n")
    (tmp_path / "latin1.csv").write_bytes("theta_o,phi_o,theta_i,phi_i,f_r\n0,0,0,0,0.3 é\n".encode("latin-1"))
    (tmp_path / "a_file").write_text("")
    (tmp_path / "folder.npy").mkdir()
    return tmp_path


# Each case: argv after the verb. All must fail fast (before any long computation).
CASES = {
    "render": [
        [],                                                   # missing scene and --out
        ["scene.toml"],                                       # missing --out
        ["missing.toml", "--out", "x.npy"],
        ["bad.toml", "--out", "x.npy"],
        ["wrong.toml", "--out", "x.npy"],
        ["nan.toml", "--out", "x.npy"],
        ["multi.toml", "--out", "x.npy"],                     # a multi-line library message
        ["nocam.toml", "--out", "x.npy"],
        [".", "--out", "x.npy"],
        ["scene.toml", "--out", "x.jpg"],
        ["scene.toml", "--out", "x"],
        ["scene.toml", "--out", "folder.npy"],
        ["scene.toml", "--out", "a_file/x.npy"],
        ["scene.toml", "--out", "/proc/x.npy"],
        ["scene.toml", "--out", "x.npy", "--spp", "0"],
        ["scene.toml", "--out", "x.npy", "--spp", "-3"],
        ["scene.toml", "--out", "x.npy", "--spp", "1.5"],
        ["scene.toml", "--out", "x.npy", "--seed", "-1"],
        ["scene.toml", "--out", "x.npy", "--seed", "one"],
        ["scene.toml", "--out", "x.npy", "--shading", "smooth"],
        ["scene.toml", "--out", "x.npy", "--estimator", "best"],
        ["scene.toml", "--out", "x.npy", "--sampler", "halton"],
        ["scene.toml", "--out", "x.png", "--exposure", "nan"],
        ["scene.toml", "--out", "x.png", "--exposure", "-1"],
        ["scene.toml", "--out", "x.png", "--exposure", "0"],
        ["scene.toml", "--out", "x.png", "--exposure", "inf"],
    ],
    "probe": [
        ["scene.toml"],
        ["scene.toml", "--at", "0,0,1"],
        ["scene.toml", "--at", "0,0", "--normal", "0,0,1"],
        ["scene.toml", "--at", "a,b,c", "--normal", "0,0,1"],
        ["scene.toml", "--at", "nan,0,0", "--normal", "0,0,1"],
        ["scene.toml", "--at", "0,0,1", "--normal", "0,0,0"],
        ["scene.toml", "--at", "0,0,1", "--normal", "0,0,1", "--wo", "0,0,1", "--toward-camera"],
        ["nocam.toml", "--at", "0,0,1", "--normal", "0,0,1", "--toward-camera"],
        ["scene.toml", "--at", "0,0,1", "--normal", "0,0,1", "--samples", "0"],
        ["scene.toml", "--at", "0,0,1", "--normal", "0,0,1", "--samples", "many"],
        ["scene.toml", "--at", "0,0,1", "--normal", "0,0,1", "--material", "nope"],  # was a KeyError traceback
        ["scene.toml", "--at", "0,0,1", "--normal", "0,0,1", "--seed", "-2"],
        ["missing.toml", "--at", "0,0,1", "--normal", "0,0,1"],
    ],
    "gonio": [
        [],
        ["lambert"],
        ["nope", "--out", "g.csv"],
        ["lambert", "--out", "g.csv", "--param", "kd=2"],
        ["lambert", "--out", "g.csv", "--param", "zz=1"],
        ["lambert", "--out", "g.csv", "--param", "kd"],
        ["lambert", "--out", "g.csv", "--param", "kd=1,2"],
        ["lambert", "--out", "g.csv", "--noise", "gaussian:-1"],
        ["lambert", "--out", "g.csv", "--noise", "gaussian:nan"],
        ["lambert", "--out", "g.csv", "--noise", "gaussian"],
        ["lambert", "--out", "g.csv", "--noise", "poisson:0"],
        ["lambert", "--out", "g.csv", "--noise", "laplace:1"],
        ["lambert", "--out", "g.csv", "--noise", "none", "--no-sigma"],
        ["lambert", "--out", "g.csv", "--grid", "theta_i=0:90:0"],
        ["lambert", "--out", "g.csv", "--grid", "theta_i=nan"],
        ["lambert", "--out", "g.csv", "--grid", "theta_i="],
        ["lambert", "--out", "g.csv", "--grid", "bogus=1"],
        ["lambert", "--out", "g.csv", "--distance", "0"],
        ["lambert", "--out", "g.csv", "--intensity", "inf"],
        ["lambert", "--out", "g.csv", "--geometry", "blob"],
        ["lambert", "--out", "g.csv", "--seed", "-1"],
        ["lambert", "--out", "/proc/g.csv"],
        ["lambert", "--out", "folder.npy"],
    ],
    "fit": [
        [],
        ["m.csv"],
        ["m.csv", "--model", "lambert"],
        ["missing.csv", "--model", "lambert", "--out", "fo"],
        ["bad.csv", "--model", "lambert", "--out", "fo"],
        ["latin1.csv", "--model", "lambert", "--out", "fo"],
        ["folder.npy", "--model", "lambert", "--out", "fo"],
        ["m.csv", "--model", "nope", "--out", "fo"],
        ["m.csv", "--model", "lambert", "--out", "fo", "--walkers", "0"],
        ["m.csv", "--model", "lambert", "--out", "fo", "--steps", "0"],
        ["m.csv", "--model", "lambert", "--out", "fo", "--fit", "zz"],
        ["m.csv", "--model", "lambert", "--out", "fo", "--fit", "kd", "--fix", "kd=0.5"],
        ["m.csv", "--model", "lambert", "--out", "fo", "--fix", "kd=0.5"],
        ["m.csv", "--model", "lambert", "--out", "fo", "--fix", "=0.5"],
        ["m.csv", "--model", "lambert", "--out", "fo", "--fix", "kd=abc"],
        ["m.csv", "--model", "lambert", "--out", "fo", "--seed", "-1"],
        ["m.csv", "--model", "lambert", "--out", "a_file"],
        ["m.csv", "--model", "lambert", "--out", "/proc/fo"],
    ],
    "albedo": [
        [],
        ["lambert"],
        ["nope", "--theta", "0"],
        ["lambert", "--theta", "91"],
        ["lambert", "--theta", "-1"],
        ["lambert", "--theta", "nan"],
        ["lambert", "--theta", "x"],
        ["lambert", "--theta", "0", "--phi", "inf"],
        ["lambert", "--theta", "0", "--samples", "1"],
        ["lambert", "--theta", "0", "--samples", "2.5"],
        ["lambert", "--theta", "0", "--samples", "lots"],
        ["lambert", "--theta", "0", "--samples", "16", "--estimator", "nope"],
        ["lambert", "--theta", "0", "--samples", "16", "--sampler", "nope"],
        ["lambert", "--theta", "0", "--samples", "16", "--param", "kd=1,2"],
        ["lambert", "--theta", "0", "--samples", "16", "--param", "kd=nan"],
        ["lambert", "--theta", "0", "--samples", "16", "--param", "kd=-1"],
        ["lambert", "--theta", "0", "--samples", "16", "--seed", "-1"],
    ],
    "check": [
        [],
        ["nope"],
        ["lambert", "--param", "kd=-1"],
        ["lambert", "--param", "kd"],
        ["lambert", "--param", "zz=1"],
        ["lambert", "--seed", "x"],
    ],
    "list": [
        ["extra"],
        ["--quick"],
    ],
    "run": [
        [],
        ["nope", "--out", "rep"],
        ["lobes", "--jobs", "0", "--out", "rep"],                # was accepted
        ["lobes", "--jobs", "-1", "--out", "rep"],               # was accepted
        ["lobes", "--seed", "-1", "--out", "rep"],               # was numpy's "expected non-negative integer"
        ["lobes", "--seed", "x", "--out", "rep"],
        ["lobes", "--quick", "--out", "/proc/rep"],
        ["lobes", "--quick", "--out", "a_file"],
    ],
    "report": [
        ["extra"],
        ["--jobs", "0", "--out", "rep"],                         # was accepted (and ran the whole report)
        ["--seed", "-1", "--out", "rep"],
        ["--quick", "--out", "/proc/rep"],
        ["--quick", "--out", "a_file"],
    ],
    "bench": [
        ["extra"],
        ["--out", "/proc/x"],                                    # failed only after the whole benchmark
        ["--out", "a_file"],
        ["--quick", "--jobs", "2"],
    ],
}


def _cases():
    for verb in VERBS:
        for argv in CASES.get(verb, []) + [["--no-such-option"]]:
            yield pytest.param(verb, argv, id=f"{verb} {' '.join(argv)}".strip())


def run_main(argv, capsys):
    """``(status, stdout, stderr)`` of ``cli.main(argv)``, SystemExit included."""
    try:
        status = cli.main(argv)
    except SystemExit as exc:
        status = exc.code
    out, err = capsys.readouterr()
    return status, out, err


def assert_clean_failure(verb, status, err):
    assert status not in (0, None), f"exit status {status}"
    assert "Traceback" not in err, err
    lines = [line for line in err.splitlines() if line.strip()]
    assert lines, "nothing on stderr"
    assert lines[-1].startswith(f"radiometry {verb}: error: "), err
    if status == 2 and not lines[-1].startswith(f"radiometry {verb}: error: argument") and "usage:" not in err:
        assert len(lines) == 1, f"more than one line on stderr:\n{err}"


def test_every_verb_has_failure_cases():
    missing = [v for v in VERBS if v not in CASES]
    assert not missing, f"add failure cases for the new verb(s) {missing} to CASES"
    for verb in ("list", "run", "report", "render", "probe", "albedo", "check", "fit", "gonio", "bench"):
        assert verb in VERBS


@pytest.mark.parametrize("verb", VERBS)
def test_every_verb_has_help(verb, capsys):
    status, out, _ = run_main([verb, "--help"], capsys)
    assert status == 0 and out.startswith("usage: radiometry " + verb)


@pytest.mark.parametrize("verb, argv", list(_cases()))
def test_bad_options_fail_with_one_line(verb, argv, files, capsys):
    status, _, err = run_main([verb, *argv], capsys)
    assert_clean_failure(verb, status, err)
    assert not (files / "x.npy").exists() and not (files / "rep").exists()


def test_no_verb_and_unknown_verb(capsys):
    for argv in ([], ["nope"], ["--debug"]):
        status, _, err = run_main(argv, capsys)
        assert status == 2 and "Traceback" not in err and "radiometry: error:" in err


# -- internal errors, interrupts, --debug ----------------------------------------------------

def _patched(monkeypatch, exc):
    def boom(args):
        raise exc

    real = cli.build_parser

    def parser(*only):
        p = real(*only)
        sub = next(a for a in p._actions if isinstance(a, argparse._SubParsersAction))
        sub.choices["list"].set_defaults(func=boom)
        return p

    monkeypatch.setattr(cli, "build_parser", parser)


@pytest.mark.parametrize("exc, status, text", [
    (ValueError("first line\n  [[1, 2],\n   [3, 4]]"), 2, "radiometry list: error: first line [[1, 2], [3, 4]]"),
    (OSError(28, "No space left on device"), 2, "radiometry list: error: [Errno 28] No space left on device"),
    (MemoryError("Unable to allocate 3.6 TiB"), 2, "radiometry list: error: out of memory (Unable to allocate 3.6 TiB)"),
    (KeyboardInterrupt(), 130, "radiometry list: interrupted"),
    (KeyError("x"), 1, "radiometry list: internal error: KeyError: 'x' (run with --debug for the traceback)"),
    (RuntimeError("bug"), 1, "radiometry list: internal error: RuntimeError: bug (run with --debug for the traceback)"),
])
def test_any_exception_is_one_line_and_debug_shows_it(monkeypatch, capsys, exc, status, text):
    _patched(monkeypatch, exc)
    got, _, err = run_main(["list"], capsys)
    assert got == status and err == text + "\n"
    if not isinstance(exc, KeyboardInterrupt):
        with pytest.raises(type(exc)):
            cli.main(["--debug", "list"])


def test_interrupt_while_the_parser_imports_the_library(monkeypatch, capsys):
    # Ctrl-C in the first second (build_parser imports most of the library) was a traceback.
    def interrupted(*only):
        raise KeyboardInterrupt

    monkeypatch.setattr(cli, "build_parser", interrupted)
    status, _, err = run_main(["list"], capsys)
    assert status == 130 and err == "radiometry: interrupted\n"


# -- as a user sees it: subprocesses ---------------------------------------------------------

SUBPROCESS_CASES = [
    ["render", "wrong.toml", "--out", "x.npy"],
    ["fit", "bad.csv", "--model", "lambert", "--out", "fo"],
    ["albedo", "lambert", "--theta", "91"],
]


def _python(argv, cwd):
    return subprocess.run([sys.executable, "-m", "radiometry.cli", *argv], cwd=cwd, env=ENV,
                          capture_output=True, text=True, timeout=120)


@pytest.mark.parametrize("argv", SUBPROCESS_CASES, ids=" ".join)
def test_subprocess_one_line(argv, files):
    proc = _python(argv, files)
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.count("\n") == 1 and proc.stderr.startswith(f"radiometry {argv[0]}: error: "), proc.stderr
    assert proc.stdout == ""


def test_subprocess_debug_shows_the_traceback(files):
    proc = _python(["--debug", "render", "wrong.toml", "--out", "x.npy"], files)
    assert proc.returncode == 1
    assert "Traceback (most recent call last)" in proc.stderr
    assert proc.stderr.strip().splitlines()[-1].startswith("radiometry.scene.SceneError: wrong.toml: camera.width: ")


def test_subprocess_argparse_error(files):
    proc = _python(["render", "scene.toml", "--out", "x.npy", "--spp", "many", "--bogus"], files)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert proc.stderr.strip().splitlines()[-1].startswith("radiometry render: error: argument --spp")
