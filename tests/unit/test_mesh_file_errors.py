"""Mesh files are read as they are or refused: errors name the file (and line), notes name the object.

Nothing in a mesh file is repaired into a different mesh: an OBJ face index 0
(OBJ indices start at 1), an index out of range, a face of fewer than three
corners or a non-finite coordinate is a SceneError naming the scene file, the
key, the mesh file and, for the line-based formats (OBJ, OFF, ASCII STL),
the line. What a file holds that shading does not use is a SceneWarning
naming the object. glTF node transforms are applied, normals by the inverse
transpose, and a mirroring transform keeps the faces front-facing.
"""

from __future__ import annotations

import json
import os
import struct
import subprocess
import sys
import textwrap
import warnings
from pathlib import Path

import numpy as np
import pytest

from radiometry.scene import SceneError, SceneWarning, load_scene

SCENE = textwrap.dedent("""\
    [materials.m]
    brdf = "lambert"

    [[objects]]
    name = "thing"
    mesh = "{mesh}"
    material = "m"
""")
TRI = "v 0 0 0\nv 1 0 0\nv 0 1 0\n"


def _load(tmp_path, name: str, data):
    (tmp_path / name).write_bytes(data if isinstance(data, bytes) else data.encode())
    (tmp_path / "scene.toml").write_text(SCENE.format(mesh=name))
    return load_scene(tmp_path / "scene.toml")


def _notes(tmp_path, name: str, data) -> tuple[list[str], object]:
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        scene = _load(tmp_path, name, data)
    return [str(w.message) for w in caught if issubclass(w.category, SceneWarning)], scene.objects[0]


OBJ_ERRORS = {
    "index 0": (TRI + "f 0 1 2\n", r"line 4: vertex index 0 is invalid \(OBJ indices start at 1"),
    "index 0 later": (TRI + "f 1 2 3\n\n# c\nf 1 2 0\n", r"line 7: vertex index 0 is invalid"),
    "beyond": (TRI + "f 1 2 4\n", r"line 4: vertex index 4 is beyond the 3 in the file"),
    "before the first": (TRI + "f -4 1 2\n", r"line 4: vertex index -4 reaches before the first one"),
    "two corners": (TRI + "f 1 2\n", r"line 4: a face needs at least 3 corners, got 2"),
    "nan vertex": ("v 0 0 0\nv 1 nan 0\nv 0 1 0\nf 1 2 3\n", r"line 2: vertex is not finite"),
    "inf vertex": ("v 0 0 0\nv 1 0 0\nv 0 1 -inf\nf 1 2 3\n", r"line 3: vertex is not finite"),
    "nan normal": (TRI + "vn 0 0 1\nvn nan 0 1\nf 1//1 2//2 3//1\n", r"line 5: normal is not finite"),
    "uv index 0": (TRI + "vt 0 0\nf 1/0 2/1 3/1\n", r"line 5: texture coordinate index 0 is invalid"),
    "normal beyond": (TRI + "vn 0 0 1\nf 1//1 2//1 3//2\n", r"line 5: normal index 2 is beyond the 1"),
    "mixed corners": (TRI + "vt 0 0\nf 1/1 2/1 3/1\nf 1 2 3\n", r"line 6: face corner '1' is not of the form v/vt"),
    "not a number": (TRI + "v 1 2 x\nf 1 2 3\n", r"line 4: 'v' needs numbers, got '1 2 x'"),
    "two numbers": (TRI + "v 1 2\nf 1 2 3\n", r"line 4: 'v' needs 3 or 4 or 6 or 7 numbers, got 2"),
    "unknown": (TRI + "fo 1 2 3\n", r"line 4: unknown statement 'fo'"),
    "free-form": (TRI + "curv 0 1 1 2\n", r"line 4: free-form geometry \('curv'\) is not supported"),
    "no faces": (TRI, r"has no faces"),
}


@pytest.mark.parametrize("case", sorted(OBJ_ERRORS))
def test_obj_errors_name_file_and_line(case, tmp_path):
    text, message = OBJ_ERRORS[case]
    where = r"scene\.toml: objects\[0\]\.mesh: (cannot read )?mesh file 'bad\.obj'.*"
    with pytest.raises(SceneError, match=where + message):
        _load(tmp_path, "bad.obj", text)


def test_obj_index_zero_is_not_read_as_the_last_vertex(tmp_path):
    """On main, 'f 0 1 2' became the triangle (last vertex, 1st, 2nd): a different mesh, no error."""
    with pytest.raises(SceneError, match="index 0 is invalid"):
        _load(tmp_path, "zero.obj", TRI + "v 5 5 5\nf 0 1 2\n")


def test_obj_statements_that_are_read(tmp_path):
    """Relative and forward indices, a quad (fan), a continued line, comments."""
    text = "f 1 2 3 4 # a quad before its vertices\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf -4 \\\n -2 -1\n"
    obj = _load(tmp_path, "ok.obj", text).objects[0]
    np.testing.assert_array_equal(obj.faces, [[0, 1, 2], [0, 2, 3], [0, 2, 3]])
    np.testing.assert_array_equal(obj.vertices, [[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]])


def test_obj_notes_name_the_object(tmp_path):
    text = ("mtllib a.mtl\nusemtl red\no part\ng g1\ns 1\nv 0 0 0 1 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0 0.5\n"
            "f 1/1 2/1 3/1\nl 1 2\np 3\n")
    notes, obj = _notes(tmp_path, "noted.obj", text)
    assert all("scene.toml: objects[0] ('thing'): mesh file 'noted.obj': " in n for n in notes), notes
    joined = "\n".join(notes)
    for part in ("material libraries ('a.mtl') are not read", "material assignments are not used",
                 "1 line and 1 point statements are ignored", "smoothing groups are ignored",
                 "colours or weights of 1 vertices are ignored", "third texture coordinate (w) of 1"):
        assert part in joined, (part, notes)
    assert len(obj.faces) == 1


_PLY = ("ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float y\nproperty float z\n"
        "element face {n}\nproperty list uchar int vertex_indices\nend_header\n")
OTHER_ERRORS = {
    "off.off": ("OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 3\n", r"line 6: face index out of range \[0, 3\)"),
    "off2.off": ("OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n2 0 1\n", r"line 6: a face needs at least 3 corners"),
    "off3.off": ("OFF\n3 1 0\n0 0 0\n1 nan 0\n0 1 0\n3 0 1 2\n", r"line 4: vertex is not finite"),
    "nan.stl": ("solid x\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0 0\nvertex nan 1 0\n"
                "endloop\nendfacet\nendsolid x\n", r"line 6: vertex is not finite"),
    "four.stl": ("solid x\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0 0\nvertex 0 1 0\nvertex 1 1 0\n"
                 "endloop\nendfacet\nendsolid x\n", r"line 8: a facet needs 3 vertices, got 4"),
    "two.ply": (_PLY.format(n=2) + "0 0 0\n1 0 0\n1 1 0\n0 1 0\n3 0 1 2\n2 0 1\n",
                r"face 1 has 2 corners; a face needs at least 3"),
    "short.ply": (_PLY.format(n=1) + "0 0 0\n1 0 0\n1 1 0\n0 1 0\n3 0 1\n",
                  r"line 14: 'face' row does not match its properties in the header"),
    "nanbin.stl": (b"\0" * 80 + struct.pack("<I", 1) + np.array([0, 0, 1, 0, 0, 0, 1, 0, 0, np.nan, 1, 0], "<f4")
                   .tobytes() + b"\0\0", r"vertex 2 is not finite"),
}


@pytest.mark.parametrize("name", sorted(OTHER_ERRORS))
def test_other_format_errors(name, tmp_path):
    data, message = OTHER_ERRORS[name]
    with pytest.raises(SceneError, match=rf"objects\[0\]\.mesh: (cannot read )?mesh file '{name}'.*" + message):
        _load(tmp_path, name, data)


def test_stl_corners_are_welded_exactly_and_flipped_facet_normals_noted(tmp_path):
    facet = "facet normal {n}\nouter loop\nvertex {a}\nvertex {b}\nvertex {c}\nendloop\nendfacet\n"
    text = ("solid x\n" + facet.format(n="0 0 1", a="0 0 0", b="1 0 0", c="0 1 0")
            + facet.format(n="0 0 -1", a="1 0 0", b="1 1 0", c="0 1 0")  # stored normal against the winding
            + facet.format(n="0 0 0", a="1 0 0", b="1 0 1e-30", c="1 1 0") + "endsolid x\n")
    notes, obj = _notes(tmp_path, "two.stl", text)
    assert len(obj.vertices) == 5  # (1, 0, 1e-30) is not (1, 0, 0): welding is exact, not by tolerance
    np.testing.assert_array_equal(obj.faces, [[0, 1, 2], [1, 3, 2], [1, 4, 3]])
    assert any("stored normals of 1 facets point against their vertex winding" in n for n in notes), notes


# -- glTF ----------------------------------------------------------------------------------------

def _glb(doc: dict, binary: bytes) -> bytes:
    text = json.dumps(doc).encode()
    text += b" " * (-len(text) % 4)
    binary += b"\0" * (-len(binary) % 4)
    return (b"glTF" + struct.pack("<II", 2, 28 + len(text) + len(binary))
            + struct.pack("<II", len(text), 0x4E4F534A) + text + struct.pack("<II", len(binary), 0x004E4942) + binary)


POSITIONS = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], "<f4")
NORMALS = np.array([[0, 0, 1], [0, 0.6, 0.8], [0.6, 0, 0.8]], "<f4")


def _triangle(node=None, primitive=None, indices=(0, 1, 2), **top) -> bytes:
    """A GLB of one triangle (POSITION, NORMAL, uint16 indices) in one node."""
    binary = POSITIONS.tobytes() + NORMALS.tobytes() + np.array(indices, "<u2").tobytes()
    doc = {
        "asset": {"version": "2.0"},
        "buffers": [{"byteLength": len(binary)}],
        "bufferViews": [{"buffer": 0, "byteOffset": start, "byteLength": length}
                        for start, length in ((0, 36), (36, 36), (72, 6))],
        "accessors": [{"bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC3"},
                      {"bufferView": 1, "componentType": 5126, "count": 3, "type": "VEC3"},
                      {"bufferView": 2, "componentType": 5123, "count": 3, "type": "SCALAR"}],
        "meshes": [{"primitives": [{"attributes": {"POSITION": 0, "NORMAL": 1}, "indices": 2, **(primitive or {})}]}],
        "nodes": [{"mesh": 0, **(node or {})}],
        "scenes": [{"nodes": [0]}],
        **top,
    }
    return _glb(doc, binary)


def test_gltf_node_transform_is_applied_to_positions_and_normals(tmp_path):
    # 90 degrees about z, then scale x by 2, then translate: p' = T + R S p.
    s = np.sqrt(0.5)
    node = {"translation": [1, 2, 3], "rotation": [0, 0, s, s], "scale": [2, 1, 1]}
    obj = _load(tmp_path, "t.glb", _triangle(node)).objects[0]
    rs = np.array([[0, -1, 0], [1, 0, 0], [0, 0, 1]]) @ np.diag([2, 1, 1])
    np.testing.assert_allclose(obj.vertices, POSITIONS @ rs.T + [1, 2, 3], rtol=0, atol=1e-15)
    n = NORMALS.astype(float) @ np.linalg.inv(rs)
    np.testing.assert_allclose(obj.vertex_normals, n / np.linalg.norm(n, axis=1, keepdims=True), rtol=0, atol=1e-15)


def test_gltf_mirroring_transform_keeps_faces_front_facing(tmp_path):
    obj = _load(tmp_path, "m.glb", _triangle({"scale": [-1, 1, 1]})).objects[0]
    np.testing.assert_array_equal(obj.faces, [[2, 1, 0]])
    np.testing.assert_allclose(obj.face_normals, [[0, 0, 1]])  # the file's front side, as its normals say
    assert obj.vertex_normals[:, 2].min() > 0


GLTF_ERRORS = {
    "nan matrix": (dict(node={"matrix": [1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, float("nan"), 0, 0, 1]}),
                   r"glTF nodes\[0\] has a transform that is not finite"),
    "singular": (dict(node={"scale": [1, 0, 1]}), r"glTF nodes\[0\] has a singular transform"),
    "indices beyond": (dict(primitive={"attributes": {"POSITION": 0}, "indices": 1}),
                       r"accessor 1 \(indices\) must hold unsigned integers"),
    "extension": (dict(extensionsRequired=["KHR_draco_mesh_compression"]),
                  r"requires glTF extensions KHR_draco_mesh_compression"),
    "outside buffer": (dict(buffers=[{"byteLength": 10}]), r"glTF buffers\[0\] holds \d+ bytes|outside its buffer"),
}


@pytest.mark.parametrize("case", sorted(GLTF_ERRORS))
def test_gltf_errors(case, tmp_path):
    kwargs, message = GLTF_ERRORS[case]
    with pytest.raises(SceneError, match=r"mesh file 'bad\.glb'.*" + message):
        _load(tmp_path, "bad.glb", _triangle(**kwargs))


def test_gltf_index_out_of_range(tmp_path):
    with pytest.raises(SceneError, match=r"accessor 2 \(indices\) has indices outside \[0, 3\)"):
        _load(tmp_path, "idx.glb", _triangle(indices=[0, 1, 7]))


def test_gltf_notes(tmp_path):
    lines = {"attributes": {"POSITION": 0}, "mode": 1}
    doc_extra = {"materials": [{"name": "paint"}]}
    data = _triangle(primitive={"attributes": {"POSITION": 0, "NORMAL": 1, "TEXCOORD_1": 0, "TANGENT": 1}},
                     **doc_extra)
    notes, _ = _notes(tmp_path, "n.glb", data)
    joined = "\n".join(notes)
    assert "attributes TANGENT, TEXCOORD_1 are not used" in joined, notes
    assert "materials are not used" in joined, notes
    doc = json.loads(data[20:20 + struct.unpack_from("<I", data, 12)[0]])
    doc["meshes"][0]["primitives"].append(lines)
    doc["meshes"].append({"primitives": [{"attributes": {"POSITION": 0}}]})  # in no node
    notes, obj = _notes(tmp_path, "n2.glb", _glb(doc, data[28 + struct.unpack_from("<I", data, 12)[0]:]))
    joined = "\n".join(notes)
    assert "primitives[1] is a line primitive, ignored" in joined and "1 glTF meshes are in no node" in joined, notes
    assert len(obj.faces) == 1


def test_gltf_buffers_only_beside_the_file(tmp_path):
    (tmp_path / "sub").mkdir()
    os.mkfifo(tmp_path / "fifo.bin")
    for uri, message in (("../x.bin", "must name a file in the glTF's folder"),
                         ("/etc/passwd", "must name a file in the glTF's folder"),
                         ("fifo.bin", "glTF buffer file 'fifo.bin' is not a regular file"),
                         ("missing.bin", "cannot read glTF buffer file 'missing.bin'")):
        doc = {"asset": {"version": "2.0"}, "buffers": [{"uri": uri, "byteLength": 36}],
               "bufferViews": [{"buffer": 0, "byteLength": 36}],
               "accessors": [{"bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC3"}],
               "meshes": [{"primitives": [{"attributes": {"POSITION": 0}}]}], "nodes": [{"mesh": 0}]}
        with pytest.raises(SceneError, match=message):
            _load(tmp_path / "sub" if uri == "../x.bin" else tmp_path, "b.gltf", json.dumps(doc))


# -- what the command line shows (issue 17 item 16) -----------------------------------------------

CLI_CASES = {
    "nan.stl": (OTHER_ERRORS["nan.stl"][0].encode(), "line 6: vertex is not finite: [nan, 1.0, 0.0]"),
    "nanbin.stl": (OTHER_ERRORS["nanbin.stl"][0], "vertex 2 is not finite: [nan, 1.0, 0.0]"),
    "nan.glb": (_triangle(**GLTF_ERRORS["nan matrix"][0]), "glTF nodes[0] has a transform that is not finite"),
    # A signalling NaN (0x7f800001) warns "invalid value" when widened to float64.
    "snan.stl": (OTHER_ERRORS["nanbin.stl"][0].replace(np.float32(np.nan).tobytes(), b"\x01\x00\x80\x7f"),
                 "vertex 2 is not finite: [nan, 1.0, 0.0]"),
}


@pytest.mark.parametrize("name", sorted(CLI_CASES))
def test_cli_shows_one_line_and_no_library_noise(name, tmp_path):
    """On main: numpy RuntimeWarnings (STL) or trimesh messages (GLB) came before the error."""
    data, message = CLI_CASES[name]
    (tmp_path / name).write_bytes(data)
    (tmp_path / "scene.toml").write_text(SCENE.format(mesh=name) + "[camera]\nposition = [0, 0, 3]\n"
                                         "look_at = [0, 0, 0]\nwidth = 4\nheight = 4\n")
    root = Path(__file__).resolve().parents[2]
    done = subprocess.run([sys.executable, "-m", "radiometry.cli", "render", "scene.toml", "--out", "x.npy"],
                          cwd=tmp_path, env={**os.environ, "PYTHONPATH": str(root)}, capture_output=True,
                          text=True, timeout=120)
    assert done.returncode == 2
    assert done.stderr.splitlines() == [
        f"radiometry render: error: scene.toml: objects[0].mesh: cannot read mesh file '{name}': {message}",
    ], done.stderr


def test_gltf_transforms_that_overflow_are_one_error(tmp_path):
    """Finite node matrices whose product overflows: a SceneError, not numpy's RuntimeWarning (an error here)."""
    big = {"matrix": [1e200, 0, 0, 0, 0, 1e200, 0, 0, 0, 0, 1e200, 0, 0, 0, 0, 1]}
    data = _triangle(node={**big, "children": [1]})
    doc = json.loads(data[20:20 + struct.unpack_from("<I", data, 12)[0]])
    doc["nodes"].append({**big, "mesh": 0})
    glb = _glb(doc, data[28 + struct.unpack_from("<I", data, 12)[0]:])
    with pytest.raises(SceneError, match=r"glTF nodes\[1\]: its transform times its parents' is not finite"):
        _load(tmp_path, "big.glb", glb)
    doc["nodes"] = [{"matrix": [1e60, 0, 0, 0, 0, 1e60, 0, 0, 0, 0, 1e60, 0, 0, 0, 0, 1], "mesh": 0}]
    obj = _load(tmp_path, "big1.glb", _glb(doc, data[28 + struct.unpack_from("<I", data, 12)[0]:])).objects[0]
    np.testing.assert_allclose(obj.vertex_normals, NORMALS / np.linalg.norm(NORMALS, axis=1, keepdims=True),
                               rtol=1e-7)


def test_ply_per_corner_uvs_and_notes(tmp_path):
    """Per-face texcoord lists: corners with equal UVs are one vertex; unused properties are noted."""
    head = _PLY.format(n=2).replace("vertex_indices\n", "vertex_indices\nproperty list uchar float texcoord\n")
    head = head.replace("property float z\n", "property float z\nproperty uchar red\n")
    text = head + "0 0 0 9\n1 0 0 9\n1 1 0 9\n0 1 0 9\n3 0 1 2 6 0 0 1 0 1 1\n3 0 2 3 6 0 0 0.9 1 0.5 1\n"
    notes, obj = _notes(tmp_path, "uv.ply", text)
    assert any("vertex properties red are not used" in n for n in notes), notes
    # Vertex 2 has UV (1, 1) in one face and (0.9, 1) in the other: two vertices, sorted by (vertex, UV).
    np.testing.assert_array_equal(obj.vertices[:, :2], [[0, 0], [1, 0], [1, 1], [1, 1], [0, 1]])
    np.testing.assert_array_equal(obj.faces, [[0, 1, 3], [0, 2, 4]])
