"""No library noise before the one-line error, and no misleading message.

Issue 17 item 16 (I/O part), as a user sees it: each case runs the real
command (``python -m radiometry.cli``) and its stderr must be exactly one
line that names the problem, with nothing on stdout. Found before: a
truncated OpenEXR printed OpenEXR's own diagnostics on stdout and stderr and
then "Invalid part index '0': file has 0 parts"; a symbolic-link loop was
"does not exist"; a PNG named ``.npy`` got numpy's ``allow_pickle`` hint;
``--exposure 1e308`` and ``gonio --intensity 1e308`` printed RuntimeWarnings;
``poisson:1e30`` ended in numpy's bare "lam value too large".
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from cli_scenes import small_scene

import radiometry
from radiometry.io import load_image, save_image

ROOT = Path(radiometry.__file__).resolve().parents[1]  # the code under test, also in the subprocess

ENVMAP_SCENE = '[materials.white]\nbrdf = "lambert"\n\n[[lights]]\ntype = "envmap"\nfile = "{file}"\n'
# Radiance above 1.8, so that radiance x 1e308 overflows float64.
CAMERA_SCENE = small_scene(light='type = "point"\nposition = [1, 1, 3]\nintensity = 100')


def _cli(argv, cwd) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "radiometry.cli", *argv], cwd=cwd,
                          env={**os.environ, "PYTHONPATH": str(ROOT)}, capture_output=True, text=True, timeout=300)


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    d = tmp_path_factory.mktemp("noise")
    save_image(d / "good.exr", np.ones((8, 16, 3)))
    whole = (d / "good.exr").read_bytes()
    # Cut inside the pixel data: the header parses, the first scanline chunk does not.
    (d / "cut.exr").write_bytes(whole[:-10])
    os.symlink("loop_b.exr", d / "loop_a.exr")
    os.symlink("loop_a.exr", d / "loop_b.exr")
    save_image(d / "picture.png", np.full((4, 4, 3), 0.5))
    (d / "picture.npy").write_bytes((d / "picture.png").read_bytes())
    for name in ("cut.exr", "loop_a.exr", "picture.npy"):
        (d / f"{name}.toml").write_text(ENVMAP_SCENE.format(file=name))
    (d / "cam.toml").write_text(CAMERA_SCENE)
    return d


def _one_error_line(proc, verb) -> str:
    assert proc.returncode == 2, proc.stderr
    assert proc.stdout == ""
    lines = proc.stderr.splitlines()
    assert len(lines) == 1 and proc.stderr.endswith("\n"), proc.stderr
    assert lines[0].startswith(f"radiometry {verb}: error: ")
    return lines[0]


@pytest.mark.parametrize("name, says, not_says", [
    ("cut.exr", "cut.exr is truncated or not a valid OpenEXR file", "Invalid part index"),
    ("loop_a.exr", "loop_a.exr is a loop of symbolic links", "does not exist"),
    ("picture.npy", "picture.npy is not a .npy file: its contents are a PNG image", "allow_pickle"),
])
def test_a_bad_environment_map_is_one_true_line(folder, name, says, not_says):
    proc = _cli(["probe", f"{name}.toml", "--at", "0,0,0", "--normal", "0,0,1", "--samples", "16"], folder)
    line = _one_error_line(proc, "probe")
    assert says in line and not_says not in line


def test_a_huge_exposure_saturates_quietly(folder):
    proc = _cli(["render", "cam.toml", "--out", "x.png", "--exposure", "1e308", "--quiet"], folder)
    assert proc.returncode == 0 and proc.stderr == ""


@pytest.mark.parametrize("argv, says", [
    (["--intensity", "1e308", "--noise", "poisson:1"], "the reflected radiance f_r E overflows float64"),
    (["--intensity", "1e308", "--noise", "gaussian:0.02"], "the reflected radiance f_r E overflows float64"),
    (["--noise", "poisson:1e30"], "poisson noise: the expected photon count reaches 8.11e+39 in one reading; "
                                  "allowed: at most 9.22e+18"),
])
def test_gonio_out_of_range_is_one_true_line(folder, argv, says):
    proc = _cli(["gonio", "ggx", *argv, "--out", "g.csv"], folder)
    assert says in _one_error_line(proc, "gonio")
    assert not (folder / "g.csv").exists()


def test_the_poisson_limit_is_numpys():
    # The bound the message states is the one numpy enforces: at it a draw works, just above it fails.
    from radiometry.gonio import POISSON_MAX_MEAN

    rng = np.random.default_rng(0)
    rng.poisson(POISSON_MAX_MEAN)
    with pytest.raises(ValueError, match="lam value too large"):
        rng.poisson(np.nextafter(POISSON_MAX_MEAN, np.inf))


@pytest.mark.parametrize("image, ext, says", [
    (np.full((2, 2, 3), 1e39), ".npy", "values up to 1e+39 exceed the float32 range"),
    (np.full((2, 2, 3), -1.0), ".hdr", "Radiance .hdr (RGBE) cannot store negative values (minimum -1)"),
])
def test_save_refuses_what_the_format_cannot_hold(tmp_path, image, ext, says):
    # Before: a RuntimeWarning from the float32 cast, then "contains NaN or inf"; or negatives silently 0.
    with pytest.raises(ValueError, match=re.escape(says)):
        save_image(tmp_path / f"x{ext}", image)
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("make, says", [
    (lambda d: None, "image file {p} does not exist"),
    (lambda d: os.symlink("nowhere.npy", d / "x.npy"), "image file {p} is a broken symbolic link (to 'nowhere.npy')"),
    (lambda d: (d / "x.npy").mkdir(), "image file {p} is a folder, not a file"),
    (lambda d: os.mkfifo(d / "x.npy"), "image file {p} is not a regular file (a device, FIFO or socket)"),
    (lambda d: (d / "x.npy").write_bytes(b""), "{p} is empty"),
    (lambda d: (d / "x.npy").write_bytes(b"#?RADIANCE\n"), "{p} is not a .npy file: its contents are a Radiance .hdr"),
])
def test_load_image_says_what_the_path_is(tmp_path, make, says):
    make(tmp_path)
    path = tmp_path / "x.npy"
    with pytest.raises(ValueError) as info:
        load_image(path)
    assert str(info.value).startswith(says.format(p=path))
