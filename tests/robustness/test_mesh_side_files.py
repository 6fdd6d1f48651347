"""A mesh's side files are never opened, a scene file must be a regular file, Ctrl-C gets through.

On main, trimesh resolved an OBJ's ``mtllib``: a FIFO there hung ``render``
forever, ``mtllib /etc/passwd`` was opened and parsed, and trimesh's
``except BaseException`` around material loading swallowed the Ctrl-C that
ended the wait (the render went on and exited 0). ``load_scene('/dev/zero')``
read until memory ran out. The subprocesses here have timeouts (and the
``/dev/zero`` one an address-space limit) so that the old behaviour fails
rather than hangs.
"""

from __future__ import annotations

import os
import resource
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

from radiometry.scene import MAX_SCENE_BYTES, SceneError, load_scene

ROOT = Path(__file__).resolve().parents[2]
ENV = {**os.environ, "PYTHONPATH": str(ROOT)}

SCENE = textwrap.dedent("""\
    [camera]
    position = [0.5, 0.5, 3]
    look_at = [0.5, 0.5, 0]
    width = {size}
    height = {size}

    [materials.m]
    brdf = "lambert"

    [[objects]]
    mesh = "{mesh}"
    material = "m"

    [[lights]]
    type = "dome"

    [render]
    spp = {spp}
""")
TRI = "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n"


def _scene(folder: Path, obj: str, size: int = 8, spp: int = 1) -> Path:
    (folder / "m.obj").write_text(obj)
    (folder / "scene.toml").write_text(SCENE.format(mesh="m.obj", size=size, spp=spp))
    return folder / "scene.toml"


def _python(code: str, cwd: Path, timeout: float, limit_memory: bool = False) -> subprocess.CompletedProcess:
    def cap():  # 4 GiB of address space: a runaway read fails instead of exhausting the machine
        resource.setrlimit(resource.RLIMIT_AS, (2**32, 2**32))

    return subprocess.run([sys.executable, "-c", code], cwd=cwd, env=ENV, capture_output=True, text=True,
                          timeout=timeout, preexec_fn=cap if limit_memory else None)


def test_mtllib_naming_a_fifo_loads_promptly(tmp_path):
    os.mkfifo(tmp_path / "m.mtl")
    _scene(tmp_path, "mtllib m.mtl\n" + TRI)
    code = ("import warnings; warnings.simplefilter('ignore')\n"
            "from radiometry.scene import load_scene\nprint(len(load_scene('scene.toml').objects[0].faces))")
    done = _python(code, tmp_path, timeout=60)  # on main: blocked in open() of the FIFO, TimeoutExpired
    assert done.returncode == 0 and done.stdout.strip() == "1", done.stderr


def test_no_side_file_is_opened(tmp_path):
    """``mtllib /etc/passwd`` opens nothing: not /etc/passwd (trimesh 4), not ./passwd (trimesh 5's fallback)."""
    (tmp_path / "passwd").write_text("newmtl x\nKd 1 0 0\n")
    _scene(tmp_path, "mtllib /etc/passwd\n" + TRI)
    code = textwrap.dedent("""\
        import sys, warnings
        opened = []
        sys.addaudithook(lambda event, args: opened.append(str(args[0])) if event == "open" else None)
        from radiometry.scene import load_scene
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            load_scene("scene.toml")
        print([f for f in opened if "passwd" in f])
        print([str(w.message) for w in caught])
    """)
    done = _python(code, tmp_path, timeout=60)
    assert done.returncode == 0, done.stderr
    opened, notes = done.stdout.splitlines()
    assert opened == "[]", opened
    assert "material libraries ('/etc/passwd') are not read" in notes, notes


@pytest.mark.parametrize("name", ["/dev/zero", "fifo.toml", "link.toml"])
def test_scene_file_must_be_a_regular_file(name, tmp_path):
    os.mkfifo(tmp_path / "fifo.toml")
    os.symlink("/dev/zero", tmp_path / "link.toml")
    code = ("from radiometry.scene import load_scene, SceneError\n"
            f"try:\n    load_scene({name!r})\nexcept SceneError as e:\n    print(e)")
    done = _python(code, tmp_path, timeout=60, limit_memory=True)
    assert done.returncode == 0 and done.stdout.strip() == (
        f"{name}: cannot read the scene file: it is not a regular file "
        "(a FIFO, device or socket cannot be read as one)"), (done.stdout, done.stderr)


def test_scene_file_size_is_bounded(tmp_path):
    big = tmp_path / "big.toml"
    with open(big, "wb") as f:
        f.truncate(MAX_SCENE_BYTES + 1)  # sparse: no disk used
    limit = MAX_SCENE_BYTES
    with pytest.raises(SceneError, match=rf"is {limit + 1} bytes, more than the {limit}-byte limit"):
        load_scene(big)


# The render is interrupted while the mesh loads: the wrapper says when loading starts.
HOOKED_RENDER = """\
import sys
import radiometry.scene as scene
from radiometry.cli import main
load = scene._load_mesh_file
def announced(*args, **kwargs):
    print("loading", file=sys.stderr, flush=True)
    return load(*args, **kwargs)
scene._load_mesh_file = announced
sys.exit(main(["render", "scene.toml", "--out", "x.npy", "--quiet"]))
"""


def test_ctrl_c_while_a_mesh_loads_exits_130(tmp_path):
    """SIGINT 1.5 s after the big OBJ (whose mtllib is a FIFO) starts loading: exit 130, no image.

    On main the FIFO blocked open(); the KeyboardInterrupt it raised there was
    swallowed by trimesh, and the render finished and exited 0.
    """
    os.mkfifo(tmp_path / "m.mtl")
    n = 300  # a (n x n)-quad grid: 180 000 triangles, seconds to parse and render
    i, j = np.meshgrid(np.arange(n + 1), np.arange(n + 1), indexing="ij")
    vertices = "\n".join(f"v {x / n} {y / n} 0" for x, y in zip(i.ravel(), j.ravel()))
    k = (i[:-1, :-1] * (n + 1) + j[:-1, :-1]).ravel() + 1
    quads = "\n".join(f"f {a} {a + n + 1} {a + n + 2} {a + 1}" for a in k)
    _scene(tmp_path, f"mtllib m.mtl\n{vertices}\n{quads}\n", size=256, spp=64)
    proc = subprocess.Popen([sys.executable, "-c", HOOKED_RENDER], cwd=tmp_path, env=ENV,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert proc.stderr.readline().strip() == "loading"
        # Long enough for main's trimesh to block on the FIFO (its text pass over the file takes ~0.2 s),
        # far shorter than loading and rendering the grid here (over 10 s).
        time.sleep(1.5)
        assert proc.poll() is None, "the render finished before the interrupt: the test lost its case"
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=120)
    finally:
        proc.kill()
        proc.wait()
    assert proc.returncode == 130, err
    assert err.strip().splitlines()[-1] == "radiometry render: interrupted", err
    assert not (tmp_path / "x.npy").exists()
