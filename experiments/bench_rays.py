"""Benchmark: :class:`radiometry.rays.RayCaster` against raw embreex ``run()``.

Both trace identical rays in identical Embree scenes (the wrapper's unit
scene, robust mode): camera rays at icospheres of 5120 and 327680
triangles, and cosine-distributed shadow rays leaving the camera's hit
points. The raw side gets its float32 rays ready-made and traces them
one at a time; the wrapper pays for its float64 API (validation,
normalization, the unit-scene transform, float64 normals and the
float64/int64 outputs) but traces through Embree's 8-wide packets
(:mod:`radiometry.embree`), so the ratio wrapper/raw weighs the one
against the other and can exceed 1. Every figure is the median of several
runs, raw and wrapper interleaved so that a change in machine load hits
both alike.

Usage: ``python -m experiments.bench_rays [--quick]``. :func:`run` returns
the figures for the ``radiometry bench`` command.
"""

from __future__ import annotations

import argparse
import os
import threading
import time
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import trimesh
from embreex import rtcore_scene
from embreex.mesh_construction import TriangleMesh

from radiometry.rays import RayCaster

__all__ = ["run", "gil_released"]

SUBDIVISIONS = (4, 7)  # 5120 and 327680 triangles


def run(quick: bool = False) -> dict:
    """Measure Mrays/s of the wrapper and of raw embreex, on 1 thread and all cores.

    Parameters
    ----------
    quick : bool
        512^2 camera rays and 5 runs per figure instead of 1024^2 and 9.

    Returns
    -------
    dict
        ``cpus``, ``load_before`` / ``load_after`` (1-minute load averages:
        figures taken on a busy machine are unreliable, threaded ones most),
        ``gil`` (:func:`gil_released` on the large scene) and ``cases``:
        one dict per scene, query and thread count with ``rays``,
        ``raw_mrays``, ``wrapper_mrays``, ``ratio`` (wrapper/raw at the same
        thread count), ``vs_raw_1thread`` (wrapper over raw on one thread)
        and, on one thread, ``cpu_ratio`` (the ratio by CPU time, which a
        busy machine disturbs less than wall-clock time).
    """
    side = 512 if quick else 1024
    repeats = 5 if quick else 9
    cpus = os.cpu_count() or 1
    thread_counts = sorted({1, cpus})
    result = {"cpus": cpus, "load_before": os.getloadavg()[0], "cases": []}
    with ThreadPoolExecutor(max(cpus - 1, 1)) as pool:
        for subdivisions in SUBDIVISIONS:
            _bench_scene(subdivisions, side, repeats, thread_counts, pool, result)
    result["load_after"] = os.getloadavg()[0]
    return result


def _bench_scene(subdivisions, side, repeats, thread_counts, pool, result):
    """Append the cases of one icosphere to ``result`` (and ``gil``, from the last)."""
    mesh = trimesh.creation.icosphere(subdivisions=subdivisions)
    casters = {t: RayCaster([mesh], threads=t) for t in thread_counts}
    rc = casters[1]
    raw = rtcore_scene.EmbreeScene(robust=True)
    TriangleMesh(raw, _unit(rc, mesh.vertices), np.asarray(mesh.faces, dtype=np.int32))

    origins, directions = _camera_rays(side)
    hits = rc.intersect(origins, directions)
    points, normals = rc.hit_points(hits)[hits.hit], hits.ng[hits.hit]
    shadow_dirs = _cosine_directions(np.random.default_rng(1), normals)
    shadow_origins = rc.spawn(points, normals, shadow_dirs)

    queries = {
        "intersect (camera)": (origins, directions, "INTERSECT", lambda c, o, d: c.intersect(o, d)),
        "occluded (shadow)": (shadow_origins, shadow_dirs, "OCCLUDED", lambda c, o, d: c.occluded(o, d)),
    }
    for query, (o, d, kind, call) in queries.items():
        o32, d32 = _unit(rc, o), (d / np.linalg.norm(d, axis=1, keepdims=True)).astype(np.float32)
        fns = {}
        for t in thread_counts:
            fns[("raw", t)] = _raw_call(raw, o32, d32, kind, t, pool)
            fns[("wrapper", t)] = lambda c=casters[t], o=o, d=d, call=call: call(c, o, d)
        times, cpu = _interleaved_medians(fns, repeats)
        for t in thread_counts:
            raw_rate = len(o) / times[("raw", t)] / 1e6
            rate = len(o) / times[("wrapper", t)] / 1e6
            result["cases"].append(
                {
                    "scene": f"icosphere, {len(mesh.faces)} triangles",
                    "query": query,
                    "rays": len(o),
                    "threads": t,
                    "raw_mrays": raw_rate,
                    "wrapper_mrays": rate,
                    "ratio": rate / raw_rate,
                    "vs_raw_1thread": rate / (len(o) / times[("raw", 1)] / 1e6),
                }
            )
            if t == 1:
                # CPU time of the calling thread does not count the time the
                # other processes of a busy machine take: a steadier ratio.
                result["cases"][-1]["cpu_ratio"] = cpu[("raw", 1)] / cpu[("wrapper", 1)]
    result["gil"] = gil_released(raw, o32, d32)


def gil_released(scene, o32, d32) -> dict:
    """Whether embreex's ``run()`` lets other Python threads run meanwhile.

    A pure-Python counter spins in a second thread, first during one
    ``run()`` call, then during a sleep of the same length (the GIL free);
    were the GIL held in ``run()``, the counter would stall there.

    Returns
    -------
    dict
        ``released`` (bool), ``spins_during_run`` and ``spins_during_sleep``.
    """
    count, stop = [0], threading.Event()

    def spin():
        while not stop.is_set():
            count[0] += 1

    thread = threading.Thread(target=spin)
    thread.start()
    time.sleep(0.02)
    start, t0 = count[0], time.perf_counter()
    scene.run(o32, d32, query="OCCLUDED")
    elapsed, during = time.perf_counter() - t0, count[0] - start
    start = count[0]
    time.sleep(elapsed)
    idle = count[0] - start
    stop.set()
    thread.join()
    return {"released": bool(during > 0.2 * idle), "spins_during_run": during, "spins_during_sleep": idle}


def _unit(rc, points) -> np.ndarray:
    """World points in the caster's float32 unit scene."""
    return ((np.asarray(points, dtype=np.float64) - rc.origin) * (1.0 / rc.scale)).astype(np.float32)


def _camera_rays(side):
    """Pinhole camera 3 radii from the sphere, 40 degree field of view."""
    x = (np.arange(side) + 0.5) / side * 2 - 1
    px, py = np.meshgrid(x, x)
    half = np.tan(np.radians(20))
    d = np.column_stack([px.ravel() * half, py.ravel() * half, np.ones(side * side)])
    o = np.tile([0.0, 0.0, -3.0], (len(d), 1))
    return o, d / np.linalg.norm(d, axis=1, keepdims=True)


def _cosine_directions(rng, normals):
    """Cosine-distributed unit directions about each unit normal."""
    u = rng.random((len(normals), 2))
    r, phi = np.sqrt(u[:, 0]), 2 * np.pi * u[:, 1]
    local = np.column_stack([r * np.cos(phi), r * np.sin(phi), np.sqrt(1 - u[:, 0])])
    a = np.where(np.abs(normals[:, :1]) < 0.9, [[1.0, 0, 0]], [[0, 1.0, 0]])
    s = np.cross(normals, a)
    s /= np.linalg.norm(s, axis=1, keepdims=True)
    t = np.cross(normals, s)
    return local[:, :1] * s + local[:, 1:2] * t + local[:, 2:] * normals


def _raw_call(scene, o32, d32, kind, threads, pool):
    """``run()`` on the whole batch, or on ``threads`` equal parts.

    The caller runs the first part while the pool runs the others, as the
    wrapper's caller traces beside its workers (``RayCaster._map``).
    """
    output = 1 if kind == "INTERSECT" else None

    def part(s):
        return scene.run(o32[s], d32[s], query=kind, output=output)

    if threads == 1:
        return lambda: part(slice(None))
    parts = np.array_split(np.arange(len(o32)), threads)
    slices = [slice(p[0], p[-1] + 1) for p in parts]

    def call():
        futures = [pool.submit(part, s) for s in slices[1:]]
        part(slices[0])
        for future in futures:
            future.result()

    return call


def _interleaved_medians(fns, repeats):
    """Median wall-clock and calling-thread CPU seconds of each function."""
    for fn in fns.values():  # warm-up: Embree builds its BVH on the first run()
        fn()
    wall = {key: [] for key in fns}
    cpu = {key: [] for key in fns}
    for _ in range(repeats):
        for key, fn in fns.items():
            t0, c0 = time.perf_counter(), time.thread_time()
            fn()
            wall[key].append(time.perf_counter() - t0)
            cpu[key].append(time.thread_time() - c0)
    return {k: float(np.median(t)) for k, t in wall.items()}, {k: float(np.median(t)) for k, t in cpu.items()}


def _print(result):
    print(f"cpus {result['cpus']}, load average {result['load_before']:.2f} before, {result['load_after']:.2f} after")
    gil = result["gil"]
    print(f"embreex releases the GIL in run(): {gil['released']} (a Python thread spun "
          f"{gil['spins_during_run']} times during run(), {gil['spins_during_sleep']} during a sleep as long)")
    print(f"{'scene':30} {'query':19} {'rays':>8} {'thr':>3} {'raw Mr/s':>8} {'wrap Mr/s':>9} "
          f"{'ratio':>5} {'cpu ratio':>9} {'vs raw 1t':>9}")
    for c in result["cases"]:
        cpu = f"{c['cpu_ratio']:9.2f}" if "cpu_ratio" in c else " " * 9
        print(f"{c['scene']:30} {c['query']:19} {c['rays']:8d} {c['threads']:3d} {c['raw_mrays']:8.2f} "
              f"{c['wrapper_mrays']:9.2f} {c['ratio']:5.2f} {cpu} {c['vs_raw_1thread']:9.2f}")


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer rays and runs")
    _print(run(quick=parser.parse_args().quick))
