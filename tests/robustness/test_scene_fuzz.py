"""Hostile scene files: whatever the TOML says, load_scene raises SceneError or builds a sound scene.

The documents are hypothesis-generated dicts (wrong types, missing and
unknown keys, huge, negative, NaN and infinite numbers, empty arrays, deep
nesting, mesh and environment-map paths that do not exist, are folders,
FIFOs, links to /dev/zero or files that are not what their suffix says),
serialized to TOML text by the small writer below (sections or inline
tables), plus raw random text, mutated valid TOML and random bytes.

The contract (docs/scene-format.md, "Errors"):

* the only exception is :class:`SceneError` (a ``ValueError``), and its
  message starts with the file name and then either the key path of the
  value at fault (whose first key is in the document) or ``invalid TOML`` /
  ``cannot read the scene file``;
* no floating-point warning on the way (pytest turns RuntimeWarning into an
  error, see pyproject.toml);
* a scene that loads is sound: finite vertices, unit vertex normals, finite
  light and camera data, and a 4 x 3 render of it is finite and >= 0.

The default run tries ~560 inputs in a few seconds; ``--runslow`` runs the
same generators for 10,000 documents and 10,000 texts.
"""

from __future__ import annotations

import copy
import datetime
import io
import math
import os
import re
import struct
import tomllib
import warnings
from dataclasses import fields, is_dataclass, replace
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from radiometry.scene import KeyPath, SceneError, SceneWarning, load_scene

_HEALTH = [HealthCheck.too_slow, HealthCheck.filter_too_much, HealthCheck.data_too_large]
FAST = settings(max_examples=200, deadline=None, suppress_health_check=_HEALTH)
SLOW = settings(max_examples=10_000, deadline=None, suppress_health_check=_HEALTH)

# -- a minimal TOML writer -------------------------------------------------------------

_BARE = re.compile(r"[A-Za-z0-9_-]+\Z")


def _toml_str(text: str) -> str:
    out = ['"']
    for ch in text:
        code = ord(ch)
        if ch == '"':
            out.append('\\"')
        elif ch == "\\":
            out.append("\\\\")
        elif code < 0x20 or code == 0x7F:
            out.append(f"\\u{code:04x}")
        else:
            out.append(ch)
    out.append('"')
    return "".join(out)


def _toml_key(key: str) -> str:
    return key if _BARE.match(key) else _toml_str(key)


def _toml_value(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        return repr(value)
    if isinstance(value, str):
        return _toml_str(value)
    if isinstance(value, (datetime.datetime, datetime.date, datetime.time)):
        return value.isoformat()
    if isinstance(value, list):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{_toml_key(k)} = {_toml_value(v)}" for k, v in value.items()) + "}"
    raise TypeError(f"no TOML form for {type(value).__name__}")


def toml_dumps(doc: dict, *, sections: bool = True) -> str:
    """TOML text of ``doc``: ``[table]`` and ``[[array]]`` headers, or only inline tables."""
    lines: list[str] = []

    def table(path: list[str], node: dict) -> None:
        later = []
        for key, value in node.items():
            if sections and isinstance(value, dict):
                later.append((key, value, False))
            elif sections and isinstance(value, list) and value and all(isinstance(v, dict) for v in value):
                later.append((key, value, True))
            else:
                lines.append(f"{_toml_key(key)} = {_toml_value(value)}")
        for key, value, is_array in later:
            sub = path + [_toml_key(key)]
            for item in value if is_array else [value]:
                lines.append(f"[[{'.'.join(sub)}]]" if is_array else f"[{'.'.join(sub)}]")
                table(sub, item)

    table([], doc)
    return "\n".join(lines) + "\n"


# -- files the documents point at ---------------------------------------------------------

QUAD_OBJ = "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nvt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\nf 1/1 2/2 3/3\nf 1/1 3/3 4/4\n"
_PLY_HEAD = ("ply\nformat ascii 1.0\nelement vertex {n}\nproperty float x\nproperty float y\nproperty float z\n"
             "element face {f}\nproperty list uchar int vertex_indices\nend_header\n")


def _npy(array) -> bytes:
    buf = io.BytesIO()
    np.save(buf, array, allow_pickle=True)
    return buf.getvalue()


GOOD_MESHES = {
    "quad.obj": QUAD_OBJ.encode(),
    "tri.ply": (_PLY_HEAD.format(n=3, f=1) + "0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n").encode(),
    "tri.off": b"OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n",
    "zero_area.obj": b"v 0 0 0\nv 1 0 0\nv 2 0 0\nv 0 1 0\nf 1 2 3\nf 1 2 4\n",
    "zero_normal.obj": b"v 0 0 0\nv 1 0 0\nv 0 1 0\nvn 0 0 0\nf 1//1 2//1 3//1\n",
}
HOSTILE_MESHES = {
    "empty.obj": b"",
    "empty.ply": b"",
    "empty.stl": b"",
    "empty.glb": b"",
    "empty.off": b"",
    "binary.obj": bytes(range(256)) * 4,
    "binary.ply": bytes(range(255, -1, -1)) * 4,
    "binary.stl": b"\x00" * 80 + struct.pack("<I", 1_000_000) + b"\x00" * 50,
    "binary.glb": b"glTF" + struct.pack("<II", 2, 1000) + struct.pack("<I4s", 100, b"JSON") + b"{}",
    "binary.off": b"OFF\n3 1 0\n0 0 0\n1 0 0\n",
    "nan.obj": b"v nan nan nan\nv 1 0 0\nv 0 1 0\nf 1 2 3\n",
    "inf.obj": b"v inf 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n",
    "huge.obj": b"v 1e300 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n",
    "out_of_range.obj": b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 9\n",
    "two_corners.obj": b"v 0 0 0\nv 1 0 0\nf 1 2\n",
    "nan_normal.obj": b"v 0 0 0\nv 1 0 0\nv 0 1 0\nvn nan 0 0\nf 1//1 2//1 3//1\n",
    "nan_uv.obj": b"v 0 0 0\nv 1 0 0\nv 0 1 0\nvt nan 0\nvt 1 0\nvt 0 1\nf 1/1 2/2 3/3\n",
    "huge_uv.obj": b"v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 1e300 0\nvt 1 0\nvt 0 1\nf 1/1 2/2 3/3\n",
    "truncated.ply": (_PLY_HEAD.format(n=3, f=1) + "0 0 0\n1 0 0\n").encode(),
    "huge_count.ply": _PLY_HEAD.format(n=4_000_000_000, f=1).replace("ascii", "binary_little_endian").encode()
    + b"\x00" * 40,
    "out_of_range.ply": (_PLY_HEAD.format(n=3, f=1) + "0 0 0\n1 0 0\n0 1 0\n3 0 1 7\n").encode(),
    "nan.stl": b"solid x\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0 0\nvertex nan 1 0\n"
    b"endloop\nendfacet\nendsolid x\n",
    "fullwidth.obj": "v 0 0 0\nv １ 0 0\nv 0 1 0\nf 1 2 3\n".encode(),
}
GOOD_ENVMAPS = {"sky.npy": _npy(np.ones((4, 8, 3))), "sky.pfm": b"PF\n8 4\n-1\n" + np.ones(96, "<f4").tobytes()}
HOSTILE_ENVMAPS = {
    "empty.npy": b"",
    "text.npy": b"garbage",
    "pickled.npy": _npy(np.array([{"a": 1}], dtype=object)),
    "strings.npy": _npy(np.array(["a", "b"])),
    "complex.npy": _npy(np.ones((4, 8, 3), complex)),
    "structured.npy": _npy(np.zeros((4, 8, 3), dtype=[("a", "f4")])),
    "overflow.npy": _npy(np.full((4, 8, 3), 1e300)),
    "nan.npy": _npy(np.full((4, 8, 3), np.nan)),
    "negative.npy": _npy(-np.ones((4, 8, 3))),
    "black.npy": _npy(np.zeros((4, 8, 3))),
    "tiny.npy": _npy(np.ones((1, 1, 3))),
    "five_d.npy": _npy(np.ones((2, 2, 2, 2, 3))),
    "huge_header.npy": None,  # written by the fixture: a header claiming 240 GB
    "text.pfm": b"PF\nx y\n-1\n",
    "negative.pfm": b"PF\n-2 -2\n-1\n" + b"\x00" * 48,
    "huge.pfm": b"PF\n100000 100000\n-1\n" + b"\x00" * 48,
    "text.hdr": b"#?RADIANCE\n\n-Y 2 +X 2\n",
    "huge.hdr": b"#?RADIANCE\n\n-Y 1000000 +X 1000000\n" + b"\x00" * 16,
    "tall.hdr": b"#?RADIANCE\n\n-Y 3000000000 +X 8\n" + b"\x02\x02\x00\x08" + b"\x88\x00" * 4,
    "negative.hdr": b"#?RADIANCE\n\n-Y -2 +X 2\n" + b"\x00" * 16,
    "text.exr": b"\x76\x2f\x31\x01" + bytes(range(200)),
    "empty.exr": b"",
}
SPECIAL = ("folder.obj", "folder.npy", "notmesh.txt", "fifo.obj", "devzero.obj", "dangling.obj", "loop.obj",
           "missing.obj", "missing.npy", "sub/../quad.obj", "/", "", ".", "x" * 300 + ".obj", "nul\x00.obj")
FILE_NAMES = tuple(GOOD_MESHES) + tuple(HOSTILE_MESHES) + tuple(GOOD_ENVMAPS) + tuple(HOSTILE_ENVMAPS) + SPECIAL


def make_assets(folder: Path) -> Path:
    """Write every mesh and image file the fuzzers name into ``folder``."""
    for name, data in {**GOOD_MESHES, **HOSTILE_MESHES, **GOOD_ENVMAPS, **HOSTILE_ENVMAPS}.items():
        if data is not None:
            (folder / name).write_bytes(data)
    header = io.BytesIO()
    np.lib.format.write_array_header_1_0(
        header, {"descr": "<f8", "fortran_order": False, "shape": (100_000, 100_000, 3)})
    (folder / "huge_header.npy").write_bytes(header.getvalue() + b"\x00" * 64)
    (folder / "folder.obj").mkdir()
    (folder / "folder.npy").mkdir()
    (folder / "sub").mkdir()
    (folder / "notmesh.txt").write_text("v 0 0 0\n")
    os.mkfifo(folder / "fifo.obj")
    os.symlink("/dev/zero", folder / "devzero.obj")
    os.symlink("nowhere.obj", folder / "dangling.obj")
    os.symlink("loop.obj", folder / "loop.obj")
    return folder


@pytest.fixture(scope="module")
def assets(tmp_path_factory) -> Path:
    return make_assets(tmp_path_factory.mktemp("scene-fuzz"))


# -- the contract ------------------------------------------------------------------------

def _finite_fields(obj, where: str) -> None:
    """Every float and array field of a (light, camera, BRDF) dataclass is finite."""
    if not is_dataclass(obj):
        return
    for f in fields(obj):
        value = getattr(obj, f.name, None)
        if isinstance(value, (float, np.floating)) or (isinstance(value, np.ndarray) and value.dtype.kind == "f"):
            assert np.all(np.isfinite(value)), f"{where}.{f.name} is not finite: {value!r}"
        elif is_dataclass(value) and not isinstance(value, type):
            _finite_fields(value, f"{where}.{f.name}")


def check_scene(scene) -> None:
    """A scene that loaded is sound, and a tiny render of it is finite and >= 0."""
    for obj in scene.objects:
        assert np.all(np.isfinite(obj.vertices)), obj.name
        assert obj.faces.min() >= 0 and obj.faces.max() < len(obj.vertices)
        np.testing.assert_allclose(np.linalg.norm(obj.vertex_normals, axis=1), 1.0, atol=1e-9, err_msg=obj.name)
        lengths = np.linalg.norm(obj.face_normals, axis=1)
        assert np.all((np.abs(lengths - 1.0) < 1e-9) | (lengths == 0.0)), obj.name
        if obj.tangents is not None:
            assert np.all(np.isfinite(obj.tangents)), obj.name
    for k, light in enumerate(scene.lights):
        _finite_fields(light, f"lights[{k}]")
    for m in scene.materials:
        _finite_fields(m, f"materials.{m.name}")
        _finite_fields(m.brdf, f"materials.{m.name}.brdf")
    if scene.camera is not None:
        _finite_fields(scene.camera, "camera")
        from radiometry.render import render

        small = replace(scene, camera=replace(scene.camera, width=4, height=3))
        try:
            image = render(small, spp=2, progress=False).image
        except ValueError as exc:
            # Two clear refusals are accepted: the ray layer's, for an eye more than ~1e38
            # scene extents away (a 1e-30 object seen from 1e9), and the range rule's, for a
            # light whose irradiance on a surface is beyond float32 (render.check_representable).
            if "within float32 range of the scene" in str(exc):
                event("refused: ray origin beyond float32 range of the scene")
            elif "the largest float32 that images are stored in" in str(exc):
                event("refused: a light beyond float32 range")
            else:
                raise
            return
        assert image.shape == (3, 4, 3)
        assert np.all(np.isfinite(image)) and np.all(image >= 0.0), image


def check_error(exc: SceneError, path: Path, text: str) -> None:
    """The message names the file, then the key path (whose head is in the document) or a read/TOML problem."""
    message = str(exc)
    prefix = f"{path}: "
    assert message.startswith(prefix), message
    rest = message[len(prefix):]
    if rest.startswith(("invalid TOML: ", "cannot read the scene file: ")):
        return
    doc = tomllib.loads(text)  # the document parsed, so the problem has a key path in it
    heads = [str(KeyPath(keys=(key,))) for key in doc]
    assert any(rest.startswith(h) and rest[len(h):len(h) + 1] in (".", "[", ":") for h in heads), (
        f"no key path of the document {list(doc)} in {message!r}")
    where = rest.split(": ", 1)
    assert len(where) == 2 and where[1], message


def load_and_check(path: Path, text: str) -> str:
    """Load ``path`` (holding ``text``); return "ok" or the error's key path head, after the checks."""
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", SceneWarning)
            scene = load_scene(path)
    except SceneError as exc:
        check_error(exc, path, text)
        rest = str(exc)[len(f"{path}: "):]
        head = re.split(r"[.\[:]", rest, maxsplit=1)[0]
        return head if head in ("camera", "materials", "objects", "lights", "render", "invalid TOML",
                                "cannot read the scene file") else "an unknown top-level key"
    check_scene(scene)
    return "ok"


# -- generators ------------------------------------------------------------------------

WORDS = (
    "camera", "materials", "objects", "lights", "render", "position", "look_at", "up", "fov", "width", "height",
    "brdf", "kd", "ks", "n", "alpha_x", "alpha_y", "F0", "masking", "ka", "tangent", "mesh", "material",
    "translate", "scale", "rotate", "name", "flip_normals", "subdivisions", "segments", "rings", "size", "extents",
    "type", "intensity", "attenuation", "direction", "irradiance", "radiance", "upper_only", "sky", "ground",
    "a", "b", "c", "spp", "shading", "shadows", "estimator", "sampler", "seed", "file", "builtin", "rotation",
    "sun_direction", "sun_angle", "sun_radiance", "sky_radiance", "ground_radiance", "resolution",
    "lambert", "ggx", "beckmann", "ward", "phong", "phong-normalized", "blinn-phong", "ashikhmin-shirley", "mirror",
    "sphere", "uvsphere", "plane", "box", "disk", "bowl", "point", "directional", "ambient", "dome", "envmap",
    "sun-sky", "inverse-square", "flat", "gouraud", "exact", "mis", "auto", "sobol", "stratified", "independent",
    "white", "metal", "shiny", "objects[0]", "height-correlated", "separable",
)
EDGE_INTS = (0, 1, -1, 2, 3, 7, 8, 2**31, 2**53 + 1, 2**63 - 1, -(2**63), 2**64, 10**30, 10**31, 10**400)
EDGE_FLOATS = (0.0, -0.0, 1.0, -1.0, 0.5, 1e-4, 5e-324, 1e-300, 1e-30, 1e30, 1.0000001e30, 1e75, 1e308,
               -1e308, 89.99999999, 180.0, 360.0, 1e6, math.nan, math.inf, -math.inf)

scalars = st.one_of(
    st.booleans(),
    st.sampled_from(EDGE_INTS),
    st.integers(-5, 12),
    st.sampled_from(EDGE_FLOATS),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from(WORDS),
    st.sampled_from(FILE_NAMES),
    st.text(max_size=8),
    st.text(min_size=200, max_size=300, alphabet="ab\x00\n\"\\é"),
    st.datetimes(timezones=st.none() | st.just(datetime.timezone.utc)),
    st.dates(),
    st.times(),
)
keys = st.sampled_from(WORDS) | st.text(max_size=5)


def _deep(depth: int, leaf):
    for _ in range(depth):
        leaf = [leaf] if depth % 2 else {"a": leaf}
    return leaf


values = st.one_of(
    st.recursive(scalars, lambda inner: st.lists(inner, max_size=4) | st.dictionaries(keys, inner, max_size=4),
                 max_leaves=8),
    st.lists(st.sampled_from(EDGE_FLOATS) | st.integers(-3, 3), min_size=0, max_size=4),  # wrong-length vectors
    st.lists(st.sampled_from((0.0, 0, 1e-320, 1e30, -1e30, math.nan)), min_size=3, max_size=3),  # degenerate vectors
    st.builds(_deep, st.integers(2, 60), scalars),
    st.just([]),
    st.just({}),
)


def base_doc() -> dict:
    """A valid scene with one of every kind of table the format has."""
    return {
        "camera": {"position": [0, 0.5, 5], "look_at": [0, 0, 0], "up": [0, 1, 0], "fov": 40, "width": 8, "height": 6},
        "materials": {
            "white": {"brdf": "lambert", "kd": 0.8, "ka": 0.1},
            "metal": {"brdf": "ggx", "alpha_x": 0.1, "alpha_y": 0.4, "F0": [1.0, 0.8, 0.3], "tangent": [1, 0, 0]},
            "shiny": {"brdf": "phong", "kd": 0.3, "ks": 0.5, "n": 50},
        },
        "objects": [
            {"mesh": "sphere", "subdivisions": 1, "material": "metal", "name": "ball"},
            {"mesh": "plane", "material": "white", "scale": 3, "rotate": [-90, 0, 0], "translate": [0, -1, 0]},
            {"mesh": "box", "extents": [0.5, 0.5, 0.5], "material": "shiny", "translate": [1.5, 0, 0]},
            {"mesh": "quad.obj", "material": "white", "scale": [0.5, 0.5, 1], "flip_normals": True},
            {"mesh": "bowl", "segments": 8, "rings": 2, "material": "white", "translate": [-1.5, 0, 0]},
        ],
        "lights": [
            {"type": "point", "position": [2, 2, 3], "intensity": [20, 18, 15], "attenuation": {"a": 1, "c": 1}},
            {"type": "directional", "direction": [0, 1, 1], "irradiance": 0.5},
            {"type": "ambient", "intensity": 0.1},
            {"type": "dome", "radiance": 0.2, "up": [0, 1, 0], "upper_only": True},
            {"type": "sky", "sky": [0.3, 0.4, 0.5], "ground": 0.1, "up": [0, 1, 0]},
            {"type": "envmap", "builtin": "sun-sky", "up": [0, 1, 0], "sun_direction": [1, 1, 0],
             "resolution": [16, 32], "sun_angle": 20},
            {"type": "envmap", "file": "sky.npy", "rotation": 30, "scale": 0.5},
        ],
        "render": {"spp": 2, "shading": "phong", "shadows": True, "estimator": "auto", "sampler": "independent",
                   "seed": 1},
    }


def _slots(node):
    """Every (container, key) of a nested document."""
    items = node.items() if isinstance(node, dict) else enumerate(node) if isinstance(node, list) else ()
    for key, value in list(items):
        yield node, key
        yield from _slots(value)


@st.composite
def mutated_documents(draw) -> dict:
    doc = copy.deepcopy(base_doc())
    # Keep a random subset of the lights and objects so that a mutation is not always masked by an earlier table.
    for section in ("lights", "objects"):
        doc[section] = draw(st.lists(st.sampled_from(doc[section]), min_size=0, max_size=3)).copy()
        doc[section] = copy.deepcopy(doc[section])
    for _ in range(draw(st.integers(1, 4))):
        slots = list(_slots(doc))
        if not slots:
            break
        container, key = draw(st.sampled_from(slots))
        action = draw(st.sampled_from(("replace", "replace", "replace", "file", "delete", "add", "rename", "copy")))
        if action == "replace":
            container[key] = draw(values)
        elif action == "file":
            container[key] = draw(st.sampled_from(FILE_NAMES))
        elif action == "delete":
            del container[key]
        elif action == "copy" and isinstance(container, list):
            container.append(copy.deepcopy(container[key]))
        elif isinstance(container, dict):
            new = draw(keys)
            if action == "rename":
                container[new] = container.pop(key)
            else:
                container[new] = draw(values)
    return doc


finite = st.floats(-1e30, 1e30) | st.sampled_from((0.0, -0.0, 5e-324, 1e-300, 1e-30, 1e30, -1e30))
vectors = st.lists(finite, min_size=3, max_size=3)
colours = st.floats(0, 1e30) | st.lists(st.floats(0, 1e30), min_size=3, max_size=3)
unit_interval = st.floats(0, 1)


@st.composite
def extreme_documents(draw) -> dict:
    """Every number replaced by one anywhere in its documented range: valid scenes at the extremes."""
    doc = base_doc()
    cam = doc["camera"]
    cam.update(position=draw(vectors), look_at=draw(vectors), up=draw(vectors),
               fov=draw(st.floats(0, 180, exclude_min=True, exclude_max=True)))
    mats = doc["materials"]
    mats["white"].update(kd=draw(unit_interval), ka=draw(unit_interval))
    mats["metal"].update(alpha_x=draw(st.floats(1e-4, 1)), alpha_y=draw(st.floats(1e-4, 1)),
                         F0=draw(st.lists(unit_interval, min_size=3, max_size=3)), tangent=draw(vectors))
    ks = draw(unit_interval)
    mats["shiny"].update(kd=draw(st.floats(0, 1 - ks)), ks=ks, n=draw(st.floats(0, 1e6)))
    objects = draw(st.lists(st.sampled_from(doc["objects"]), min_size=1, max_size=3, unique_by=lambda o: o["mesh"]))
    for obj in objects:
        obj.update(translate=draw(vectors), rotate=draw(vectors),
                   scale=draw(st.floats(1e-30, 1e30) | st.lists(st.floats(1e-30, 1e30), min_size=3, max_size=3)))
    doc["objects"] = copy.deepcopy(objects)
    lights = doc["lights"]
    lights[0].update(position=draw(vectors), intensity=draw(colours),
                     attenuation=draw(st.just("inverse-square") | st.fixed_dictionaries(
                         {"a": st.floats(0, 1e30), "b": st.floats(0, 1e30), "c": st.floats(1e-30, 1e30)})))
    lights[1].update(direction=draw(vectors), irradiance=draw(colours))
    lights[2].update(intensity=draw(colours))
    lights[3].update(radiance=draw(colours), up=draw(vectors), upper_only=draw(st.booleans()))
    lights[4].update(sky=draw(colours), ground=draw(colours), up=draw(vectors))
    lights[5].update(up=draw(vectors), sun_direction=draw(vectors), sun_angle=draw(st.floats(10, 90)),
                     rotation=draw(finite), sun_radiance=draw(colours))
    lights[6].update(rotation=draw(finite), scale=draw(st.floats(1e-30, 1e30)))
    doc["lights"] = copy.deepcopy(draw(st.lists(st.sampled_from(lights), min_size=1, max_size=3)))
    doc["render"].update(spp=draw(st.integers(1, 3)), shading=draw(st.sampled_from(("flat", "gouraud", "phong", "exact"))),
                         estimator=draw(st.sampled_from(("uniform", "cosine", "brdf", "light", "mis", "auto"))),
                         sampler=draw(st.sampled_from(("independent", "stratified", "sobol"))),
                         shadows=draw(st.booleans()), seed=draw(st.integers(0, 2**64)))
    return doc


documents = st.one_of(
    mutated_documents(),
    mutated_documents(),
    mutated_documents(),
    extreme_documents(),
    extreme_documents(),
    st.dictionaries(st.sampled_from(("camera", "materials", "objects", "lights", "render")), values, max_size=5),
    st.dictionaries(keys, values, max_size=3),
)

# Raw text: random characters, TOML-ish tokens, a valid file with edits, random bytes.
_TOKENS = st.sampled_from(("[", "]", "[[", "]]", "{", "}", "=", '"', "'", "'''", '"""', ",", ".", "#", "\n", " ",
                           "\t", "\r\n", "nan", "inf", "-", "+", "1e999", "0x", "1979-05-27T07:32:00Z", "\\u0000",
                           "\x00", "\ufeff", "camera", "objects", "mesh", "= [", "9" * 4400, "[" * 3000))


@st.composite
def mutated_text(draw) -> str:
    text = toml_dumps(base_doc(), sections=draw(st.booleans()))
    for _ in range(draw(st.integers(1, 5))):
        i = draw(st.integers(0, len(text)))
        j = draw(st.integers(i, min(len(text), i + 40)))
        op = draw(st.sampled_from(("insert", "delete", "replace", "duplicate")))
        if op == "insert":
            text = text[:i] + draw(_TOKENS | st.text(max_size=3)) + text[i:]
        elif op == "delete":
            text = text[:i] + text[j:]
        elif op == "replace":
            text = text[:i] + draw(_TOKENS) + text[j:]
        else:
            text = text[:j] + text[i:j] + text[j:]
    return text


texts = st.one_of(
    st.text(max_size=200),
    st.lists(_TOKENS | st.sampled_from(WORDS), max_size=30).map("".join),
    mutated_text(),
    mutated_text(),
)


# -- the tests ---------------------------------------------------------------------------

def _write(folder: Path, text: str | bytes) -> Path:
    path = folder / "scene.toml"
    if isinstance(text, bytes):
        path.write_bytes(text)
    else:
        path.write_text(text, encoding="utf-8", newline="")
    return path


@st.composite
def serialized(draw) -> str:
    return toml_dumps(draw(documents), sections=draw(st.booleans()))


def _fuzz_document(text: str, assets: Path) -> None:
    assert isinstance(tomllib.loads(text), dict)  # the writer itself must produce valid TOML
    event(f"outcome: {load_and_check(_write(assets, text), text)}")


def _fuzz_text(data, assets: Path) -> None:
    path = _write(assets, data)
    try:
        text = data if isinstance(data, str) else data.decode("utf-8")
    except UnicodeDecodeError:
        text = ""
    event(f"outcome: {load_and_check(path, text)}")


@FAST
@given(text=serialized())
def test_fuzz_documents(text, assets):
    _fuzz_document(text, assets)


@FAST
@given(data=texts)
def test_fuzz_text(data, assets):
    _fuzz_text(data, assets)


@settings(max_examples=60, deadline=None, suppress_health_check=_HEALTH)
@given(data=st.binary(max_size=300))
def test_fuzz_bytes(data, assets):
    _fuzz_text(data, assets)


@pytest.mark.slow
@SLOW
@given(text=serialized())
def test_fuzz_documents_slow(text, assets):
    _fuzz_document(text, assets)


@pytest.mark.slow
@SLOW
@given(data=texts | st.binary(max_size=500))
def test_fuzz_text_slow(data, assets):
    _fuzz_text(data, assets)


_plain_values = st.recursive(
    st.booleans() | st.integers() | st.floats(allow_nan=False) | st.text() | st.datetimes() | st.dates() | st.times(),
    lambda inner: st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=5), inner, max_size=3),
    max_leaves=10,
)


@settings(max_examples=100, deadline=None, suppress_health_check=_HEALTH)
@given(doc=st.dictionaries(st.text(max_size=5), _plain_values, max_size=4), sections=st.booleans())
def test_toml_writer_round_trips(doc, sections):
    assert tomllib.loads(toml_dumps(doc, sections=sections)) == doc


def test_the_base_document_is_valid(assets):
    text = toml_dumps(base_doc())
    assert load_and_check(_write(assets, text), text) == "ok"


# -- every hostile file, by name ---------------------------------------------------------------

def _scene_with_mesh(name: str) -> dict:
    return {"materials": {"w": {"brdf": "lambert"}}, "objects": [{"mesh": name, "material": "w"}]}


@pytest.mark.parametrize("name", sorted(HOSTILE_MESHES) + [n for n in SPECIAL if n != "sub/../quad.obj" and not n.endswith(".npy")])
def test_hostile_mesh_files_are_scene_errors_at_the_mesh_key(name, assets):
    text = toml_dumps(_scene_with_mesh(name))
    path = _write(assets, text)
    with pytest.raises(SceneError) as info:
        load_scene(path)
    assert str(info.value).startswith(f"{path}: objects[0].mesh: "), info.value


@pytest.mark.parametrize("name", sorted(GOOD_MESHES))
def test_unusual_but_valid_mesh_files_load(name, assets):
    text = toml_dumps({**_scene_with_mesh(name),
                       "camera": {"position": [0.3, 0.3, 3], "look_at": [0.3, 0.3, 0], "width": 4, "height": 4},
                       "lights": [{"type": "point", "position": [0, 0, 2]}]})
    assert load_and_check(_write(assets, text), text) == "ok"


@pytest.mark.parametrize("name", sorted(HOSTILE_ENVMAPS) + ["folder.npy", "missing.npy", "notmesh.txt"])
def test_hostile_envmap_files_are_scene_errors_at_the_file_key(name, assets):
    text = toml_dumps({"lights": [{"type": "envmap", "file": name}]})
    path = _write(assets, text)
    with pytest.raises(SceneError) as info:
        load_scene(path)
    assert str(info.value).startswith(f"{path}: lights[0].file: "), info.value


# -- the failures the fuzzers found, pinned -------------------------------------------------

@pytest.mark.parametrize(
    "text, where",
    [
        ("x = " + "1" * 5000 + "\n", "invalid TOML"),  # tomllib raised a bare ValueError (int digit limit)
        ("a = " + "[" * 3000 + "]" * 3000 + "\n", "invalid TOML"),  # RecursionError
        ("a = " + "{b = " * 3000 + "1" + "}" * 3000 + "\n", "invalid TOML"),  # RecursionError
        ('[materials.w]\nbrdf = "lambert"\n[[objects]]\nmesh = "fifo.obj"\nmaterial = "w"\n', "objects[0].mesh"),
        ('[materials.w]\nbrdf = "lambert"\n[[objects]]\nmesh = "devzero.obj"\nmaterial = "w"\n', "objects[0].mesh"),
        ('[[lights]]\ntype = "envmap"\nfile = "empty.npy"\n', "lights[0].file"),  # EOFError
        ('[[lights]]\ntype = "envmap"\nfile = "complex.npy"\n', "lights[0].file"),  # ComplexWarning
        ('[[lights]]\ntype = "envmap"\nfile = "overflow.npy"\n', "lights[0].file"),  # overflow warning in the cast
        ('[[lights]]\ntype = "envmap"\nfile = "huge.hdr"\n', "lights[0].file"),  # MemoryError (3.6 TiB)
        ('[[lights]]\ntype = "envmap"\nfile = "tall.hdr"\n', "lights[0].file"),  # MemoryError (89 GiB)
        ('[[lights]]\ntype = "envmap"\nfile = "huge_header.npy"\n', "lights[0].file"),  # MemoryError (224 GiB)
    ],
)
def test_regressions(text, where, assets):
    path = _write(assets, text)
    with pytest.raises(SceneError) as info:
        load_scene(path)
    assert str(info.value).startswith(f"{path}: {where}"), info.value


def test_split_lobe_with_a_subnormal_probability():
    # Found by the fuzzer (kd = 5e-324): u0 / p_first overflowed with a RuntimeWarning; fixed in brdfs/base.py.
    from radiometry.brdfs.base import split_lobe

    first, u = split_lobe(np.array([0.5, 1e-324 / 2]), 5e-324)
    assert first.tolist() == [False, True] and np.all((u >= 0) & (u < 1))


def test_sky_warp_with_subnormal_sky_radiance():
    from radiometry.lights import SkyLight

    SkyLight(sky=5e-324, ground=1.0).sample(np.zeros((1, 3)), np.array([[0.5, 0.5]]))


def test_huge_envmap_rotation_keeps_the_map(assets):
    """rotation = 1e30 degrees was a misleading 'sun covers no texel' error (the azimuth lost to rounding)."""
    doc = {"lights": [{"type": "envmap", "builtin": "sun-sky", "rotation": 1e30}]}
    ref = {"lights": [{"type": "envmap", "builtin": "sun-sky", "rotation": math.fmod(1e30, 360.0)}]}
    a = load_scene(_write(assets, toml_dumps(doc))).lights[0]
    b = load_scene(_write(assets, toml_dumps(ref))).lights[0]
    np.testing.assert_array_equal(a.image, b.image)
    assert a.rotation == b.rotation
