"""Resource limits: a render's memory is bounded by its chunk, whatever the sample count.

``render(chunk=N)`` promises that memory is bounded by the chunk, whatever
the sample count. Measured with tracemalloc (render of experiments/scenes/
point_shadow.toml at 512 px wide, one middle row, chunk 2^17):

    spp 16 (a tile of 8 rows)   60 MiB before    60 MiB now
    spp 256                     111 MiB before  112 MiB now
    spp 1024                    398 MiB before  134 MiB now
    spp 1024, chunk 2^15        398 MiB before   36 MiB now   (the chunk was ignored)

Before, a tile was at least one whole row, so a row of ``width * spp``
samples beyond the chunk grew memory with spp (4096 px at spp 1e6 would
have wanted terabytes); render.py now tiles whole pixels and traces a
pixel's samples in batches, and refuses up front an spp whose per-pixel
point set alone would exceed 1 GiB. These tests keep it that way.

Tiles run on a pool of threads, each with its own chunk of temporaries, so
the bound is the chunk times the thread count: the spp tests use one thread,
and one test checks that two threads cost at most about twice the memory.
"""

from __future__ import annotations

import os
import resource
import subprocess
import sys
import time
import tracemalloc
from pathlib import Path

import numpy as np
import pytest

from radiometry.render import render
from radiometry.scene import load_scene

ROOT = Path(__file__).resolve().parents[2]

# Every pixel sees the floor (shaded, shadow rays to the light): the costly path.
SCENE = """\
[camera]
position = [0, 0.3, 1.2]
look_at = [0, 0, 0]
fov = 60
width = {width}
height = {height}

[materials.floor]
brdf = "lambert"
kd = 0.5

[materials.ball]
brdf = "phong-normalized"
kd = 0.3
ks = 0.5
n = 40

[[objects]]
mesh = "plane"
scale = 20
rotate = [-90, 0, 0]
translate = [0, -0.3, 0]
material = "floor"

[[objects]]
mesh = "sphere"
subdivisions = 2
scale = 0.25
material = "ball"

[[lights]]
type = "point"
position = [1, 2, 1]
intensity = 5
"""


@pytest.fixture(scope="module")
def scene(tmp_path_factory):
    path = tmp_path_factory.mktemp("resources") / "scene.toml"
    path.write_text(SCENE.format(width=32, height=4))
    s = load_scene(path)
    render(s, spp=1, progress=False)  # build the caster and geometry outside the measurement
    return s


def peak_mib(scene, threads: int = 1, **kwargs) -> float:
    tracemalloc.start()
    try:
        result = render(scene, progress=False, threads=threads, **kwargs)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert np.all(np.isfinite(result.image))
    return peak / 2**20


def test_memory_does_not_grow_with_spp_while_a_row_fits_the_chunk(scene):
    # 32 px x 16 spp = 512 samples a row: 4 rows a tile; 32 x 64 = 2048: one row, the whole chunk.
    low = peak_mib(scene, spp=16, chunk=2048)
    high = peak_mib(scene, spp=64, chunk=2048)
    assert high < 1.5 * low, (low, high)


def test_memory_does_not_grow_with_spp_beyond_the_chunk(scene):
    # 32 px x 512 spp = 16384 samples a row, 8 chunks of 2048: was one 16384-sample tile (8x the memory).
    low = peak_mib(scene, spp=16, chunk=2048)
    high = peak_mib(scene, spp=512, chunk=2048)
    assert high < 1.5 * low, (low, high)


def test_memory_grows_at_most_with_the_thread_count(scene):
    # 32 px x 64 spp: one row a tile, 4 tiles; 2 threads hold 2 tiles' temporaries at once.
    one = peak_mib(scene, threads=1, spp=64, chunk=2048)
    two = peak_mib(scene, threads=2, spp=64, chunk=2048)
    assert two < 2.5 * one, (one, two)


def test_smaller_chunk_means_less_memory(scene):
    # The chunk is the knob: a quarter of it, clearly less memory (it used to be ignored past one row).
    assert peak_mib(scene, spp=512, chunk=512) < 0.7 * peak_mib(scene, spp=512, chunk=4096)


def _start(tmp_path, spp: str, cap: int):
    scene = tmp_path / "scene.toml"
    scene.write_text(SCENE.format(width=4096, height=4096))
    out = tmp_path / "x.npy"

    def limit():
        resource.setrlimit(resource.RLIMIT_AS, (cap, cap))

    proc = subprocess.Popen(
        [sys.executable, "-m", "radiometry.cli", "render", str(scene), "--spp", spp, "--out", str(out), "--quiet"],
        env={**os.environ, "PYTHONPATH": str(ROOT)}, preexec_fn=limit,
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    return proc, out


def _peak_rss(pid: int) -> int | None:
    """VmHWM (peak resident set) of a running process, bytes; None once it has exited (a zombie has none)."""
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmHWM:"):
            return int(line.split()[1]) * 1024
    return None


def test_huge_spp_is_refused_up_front(tmp_path):
    # 1e8 spp: the per-pixel point set alone would be 5.2 GiB; the CLI's cap (2^20) refuses it first.
    proc, out = _start(tmp_path, "100000000", 3 << 30)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 2, err
    assert err.count("\n") == 1 and err.startswith("radiometry render: error: argument --spp: "), err
    assert "1,048,576" in err, err
    assert not out.exists()


def test_huge_render_from_the_cli_runs_in_bounded_memory(tmp_path):
    """`radiometry render --spp 1000000` at 4096 x 4096 (1.7e13 samples) under a 3 GiB address-space cap.

    It must either be refused (exit 2, one line) or render in bounded memory:
    after 8 s its peak resident set is the image (4096^2 x 3 float64 = 384
    MiB) plus one pixel's points (56 MB) plus a chunk's temporaries, well
    under 1.5 GiB. Never a traceback, a MemoryError or an output file.
    """
    proc, out = _start(tmp_path, "1000000", 3 << 30)
    deadline = time.monotonic() + 8
    peak = 0
    while time.monotonic() < deadline and proc.poll() is None:
        time.sleep(0.5)
        try:
            rss = _peak_rss(proc.pid)
        except (FileNotFoundError, ProcessLookupError):
            break
        if rss is None:
            break
        peak = max(peak, rss)
    if proc.poll() is None:
        proc.kill()
        proc.communicate()
        assert 0 < peak < 1.5 * 2**30, f"peak RSS {peak / 2**20:.0f} MiB"
    else:
        _, err = proc.communicate()
        assert proc.returncode == 2 and err.count("\n") == 1, err
        assert err.startswith("radiometry render: error: "), err
    assert not out.exists()
