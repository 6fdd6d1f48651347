"""One mesh saved in every format the scene loader reads gives the same shading data.

The reference is the mesh itself: a UV-mapped torus (seam vertices
duplicated, as UVs require) whose vertex normals are deliberately *not* the
area-weighted ones, with every number exactly representable in float32 and
UVs that are multiples of 1/32 (so glTF's ``v -> 1 - v`` is exact too). So
each format that carries a quantity must reproduce it bit for bit:

* OBJ (written here with exact decimals, and an ``mtllib``), PLY, GLB and glTF (external
  ``.bin`` buffers) carry positions, normals and UVs: the loaded object's
  vertices, normals, UVs and tangents equal the OBJ's exactly;
* OFF carries positions only (NOFF and STOFF add normals and UVs: written
  here by hand, they match too);
* STL carries positions only, one triangle at a time: its corners equal the
  torus's triangle corners exactly; with no normals or UVs in the file the
  lab uses area-weighted normals and the object has no tangents.
"""

from __future__ import annotations

import textwrap
import warnings
from pathlib import Path

import numpy as np
import pytest
import trimesh
from trimesh.visual import TextureVisuals

from radiometry.meshfiles import read_mesh
from radiometry.scene import SceneWarning, load_scene

NU, NV = 32, 16


def _torus():
    """Positions, faces, custom normals and UVs of a (NU x NV)-quad torus, float32-exact."""
    i, j = np.meshgrid(np.arange(NU + 1), np.arange(NV + 1), indexing="ij")
    u, v = (i / NU).ravel(), (j / NV).ravel()
    phi, theta = 2 * np.pi * u, 2 * np.pi * v
    ring = 1.0 + 0.35 * np.cos(theta)
    points = np.column_stack([ring * np.cos(phi), ring * np.sin(phi), 0.35 * np.sin(theta)])
    radial = np.column_stack([np.cos(theta) * np.cos(phi), np.cos(theta) * np.sin(phi), np.sin(theta)])
    # A smooth tilt (up to ~5 degrees) so that normals recomputed from faces would differ.
    tilt = radial + 0.05 * np.column_stack([np.sin(3 * phi), np.cos(5 * theta), np.sin(phi + theta)])
    tilt /= np.linalg.norm(tilt, axis=1, keepdims=True)
    f32 = lambda a: np.where(np.abs(a) < 1e-6, 0.0, a).astype(np.float32).astype(np.float64)  # noqa: E731
    index = i * (NV + 1) + j
    a, b = np.meshgrid(np.arange(NU), np.arange(NV), indexing="ij")
    p00, p10, p01, p11 = index[a, b], index[a + 1, b], index[a, b + 1], index[a + 1, b + 1]
    faces = np.concatenate([np.stack([p00, p10, p11], -1).reshape(-1, 3), np.stack([p00, p11, p01], -1).reshape(-1, 3)])
    return f32(points), faces, f32(tilt), np.column_stack([u, v])


SCENE = textwrap.dedent("""\
    [materials.m]
    brdf = "lambert"

    [[objects]]
    mesh = "{mesh}"
    material = "m"
    rotate = [10, 20, 30]
    scale = [1, 2, 0.5]
""")


@pytest.fixture(scope="module")
def saved(tmp_path_factory):
    folder = tmp_path_factory.mktemp("torus")
    points, faces, normals, uvs = _torus()
    mesh = trimesh.Trimesh(points, faces, vertex_normals=normals, visual=TextureVisuals(uv=uvs), process=False)
    for suffix in ("ply", "glb", "gltf", "off", "stl"):
        mesh.export(folder / f"t.{suffix}")
    text = lambda rows: [" ".join(repr(float(x)) for x in row) for row in rows]  # noqa: E731 - exact round trip
    obj = ["mtllib t.mtl", "usemtl shiny"] + [f"v {r}" for r in text(points)] + [f"vt {r}" for r in text(uvs)]
    obj += [f"vn {r}" for r in text(normals)] + ["f " + " ".join(f"{k + 1}/{k + 1}/{k + 1}" for k in f) for f in faces]
    (folder / "t.obj").write_text("\n".join(obj) + "\n")
    rows = text(np.hstack([points, normals, uvs]))
    tris = [f"3 {a} {b} {c}" for a, b, c in faces]
    (folder / "t_stn.off").write_text("\n".join(["STNOFF", f"{len(points)} {len(faces)} 0", *rows, *tris, ""]))
    return folder, (points, faces, normals, uvs)


def _write(folder: Path, mesh: str) -> Path:
    (folder / f"{mesh}.toml").write_text(SCENE.format(mesh=mesh))
    return folder / f"{mesh}.toml"


def _object(folder: Path, mesh: str):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SceneWarning)  # the OBJ's mtllib, the glTF's material: noted, not used
        return load_scene(_write(folder, mesh)).objects[0]


def test_the_gltf_export_has_external_buffers(saved):
    folder, _ = saved
    assert list(folder.glob("*.bin")), "trimesh's glTF writer no longer writes buffer files: the test lost a case"


@pytest.mark.parametrize("name", ["t.obj", "t.ply", "t.glb", "t.gltf", "t_stn.off"])
def test_file_arrays_are_the_mesh(saved, name):
    folder, (points, faces, normals, uvs) = saved
    data = read_mesh(folder / name)
    np.testing.assert_array_equal(data.vertices, points)
    np.testing.assert_array_equal(data.faces, faces)
    np.testing.assert_array_equal(data.normals, normals)
    np.testing.assert_array_equal(data.uvs, uvs)


@pytest.mark.parametrize("name", ["t.ply", "t.glb", "t.gltf", "t_stn.off"])
def test_every_format_shades_as_the_obj(saved, name):
    """Same world vertices, normals, tangents (from UVs) as the OBJ, to the bit."""
    folder, _ = saved
    ref, got = _object(folder, "t.obj"), _object(folder, name)
    for field in ("vertices", "faces", "vertex_normals", "face_normals", "tangents"):
        np.testing.assert_array_equal(getattr(got, field), getattr(ref, field), err_msg=field)
    # The normals are the file's, not recomputed from faces (they differ by up to ~5 degrees).
    recomputed = _object(folder, "t.off").vertex_normals
    assert np.degrees(np.arccos(np.clip(np.sum(recomputed * got.vertex_normals, 1), -1, 1))).max() > 1.0


def test_formats_without_normals_or_uvs(saved):
    """Plain OFF and STL carry positions only: area-weighted normals, no tangents."""
    folder, (points, faces, _, _) = saved
    off = read_mesh(folder / "t.off")
    np.testing.assert_allclose(off.vertices, points, rtol=0, atol=1e-10)  # trimesh writes 10 decimals
    np.testing.assert_array_equal(off.faces, faces)
    stl = read_mesh(folder / "t.stl")
    assert stl.normals is None and stl.uvs is None
    np.testing.assert_array_equal(stl.vertices[stl.faces], points[faces])  # float32 in the file: exact
    assert len(stl.vertices) == len(np.unique(points[faces].reshape(-1, 3), axis=0))  # welded exactly
    for name in ("t.off", "t.stl"):
        obj = _object(folder, name)
        assert obj.tangents is None
        # Area-weighted normals, computed here independently of the loader.
        cross = np.cross(obj.vertices[obj.faces[:, 1]] - obj.vertices[obj.faces[:, 0]],
                         obj.vertices[obj.faces[:, 2]] - obj.vertices[obj.faces[:, 0]])
        summed = np.zeros_like(obj.vertices)
        for k in range(3):
            np.add.at(summed, obj.faces[:, k], cross)
        np.testing.assert_allclose(obj.vertex_normals, summed / np.linalg.norm(summed, axis=1, keepdims=True),
                                   rtol=0, atol=1e-12)
