"""Mesh files -> the arrays shading needs: positions, triangles, normals, UVs.

:func:`read_mesh` reads an OBJ, PLY, STL, OFF, glTF or GLB file and returns a
:class:`MeshData`; the parsers are the lab's own (trimesh's resolve side
files and repair what they read), and nothing else is read. Materials, textures, colours and
every other side file a format can name are never opened (the scene's
``[materials]`` give the reflectance); the only other files opened are a
glTF's external buffers, and only as regular files in the glTF's folder.

Every file is opened with :func:`read_regular_file`: the descriptor itself
must be a regular file (not a FIFO, device or socket, whatever links lead to
it) of bounded size, so that a read can neither block nor run without end.

The readers are strict. Anything they cannot represent exactly is a
:class:`MeshFileError` (face index 0 in an OBJ, indices out of range, faces
of fewer than 3 corners, non-finite coordinates, corners that mix having and
not having normals or UVs, free-form geometry, glTF extensions a file
requires); anything a file holds that shading does not use (materials,
colours, lines and points, further UV sets, glTF tangents, skins, morph
targets, smoothing groups, STL facet normals that disagree with the winding)
is listed in :attr:`MeshData.notes`, for the caller to show. Errors in OBJ,
OFF, ASCII STL and ASCII PLY rows name the line. Interrupts are never caught.

Conventions shared by every format, so that one mesh saved in several
formats reads as the same arrays:

* A vertex is one distinct (position, UV, normal) corner: OBJ corners that
  share a position but not a UV are separate vertices, as glTF and PLY store
  them.
* UVs have their origin at the lower left (OBJ, PLY); glTF's ``v`` (origin
  upper left) is read as ``1 - v``.
* Polygons are split into a fan ``(0, i, i + 1)``.
"""

from __future__ import annotations

import base64
import json
import os
import re
import stat
import struct
import urllib.parse
from dataclasses import dataclass
from pathlib import Path

import numpy as np

__all__ = ["MeshData", "MeshFileError", "read_mesh", "read_regular_file", "MESH_SUFFIXES", "MAX_MESH_BYTES"]

#: Largest mesh file (or glTF buffer) read, in bytes (1 GiB).
MAX_MESH_BYTES = 2**30


class MeshFileError(ValueError):
    """A mesh file that cannot be read as it is; the message names the line where it has lines."""


@dataclass(frozen=True)
class MeshData:
    """What a mesh file gives shading.

    Attributes
    ----------
    vertices : (V, 3) float64
        Positions, in the file's units (glTF node transforms applied).
    faces : (F, 3) int64
        Vertex indices of the triangles, F >= 1, every index in [0, V).
    normals : (V, 3) float64 or None
        The file's vertex normals (any length), None when it has none.
    uvs : (V, 2) float64 or None
        Texture coordinates, origin at the lower left; None when it has none.
    notes : tuple of str
        What the file holds that shading does not use, one sentence each.
    """

    vertices: np.ndarray
    faces: np.ndarray
    normals: np.ndarray | None
    uvs: np.ndarray | None
    notes: tuple = ()


def read_regular_file(path: Path, limit: int) -> bytes:
    """The bytes of ``path``, a regular file of at most ``limit`` bytes.

    The file is opened without blocking and checked through its descriptor,
    so a FIFO, a device or a link to one is refused before anything is read.

    Raises
    ------
    OSError
        If it cannot be opened.
    MeshFileError
        If it is not a regular file, or is larger than ``limit``.
    """
    fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0))
    with os.fdopen(fd, "rb") as handle:
        info = os.fstat(fd)
        if not stat.S_ISREG(info.st_mode):
            raise MeshFileError("is not a regular file (a FIFO, device or socket cannot be read as one)")
        if info.st_size > limit:
            raise MeshFileError(f"is {info.st_size} bytes, more than the {limit}-byte limit")
        data = handle.read(limit + 1)
    if len(data) > limit:  # grew while being read
        raise MeshFileError(f"is more than the {limit}-byte limit")
    return data


def _widened(values) -> np.ndarray:
    """A float64 copy of file data; non-finite values are left for :func:`_finite_rows` to name.

    Widening a float32 signalling NaN raises numpy's "invalid value" warning,
    which would print before the one-line error.
    """
    with np.errstate(invalid="ignore"):
        return np.array(values, dtype=np.float64)


def _finite_rows(values: np.ndarray, what: str, lines=None) -> None:
    """Raise naming the first row (and its line) with a non-finite number."""
    bad = ~np.all(np.isfinite(values), axis=1)
    if bad.any():
        i = int(np.argmax(bad))
        # A line names the statement; without lines, the row's 0-based index does.
        where = f"line {lines[i]}: {what}" if lines is not None else f"{what} {i}"
        raise MeshFileError(f"{where} is not finite: {values[i].tolist()}")


def _fan(polygon: list) -> list:
    """Triangles ``(0, i, i + 1)`` of a polygon's corner list."""
    return [(polygon[0], polygon[i], polygon[i + 1]) for i in range(1, len(polygon) - 1)]


def _corner_vertices(corners: np.ndarray, positions, uvs, normals):
    """Unique (position, UV, normal) index triples -> vertex arrays and faces.

    ``corners`` is ``(F, 3, 3)`` (face, corner, which index; -1 = absent).
    Triples are sorted, so a file whose three indices agree keeps its
    position order.
    """
    flat = corners.reshape(-1, 3)
    span = (len(uvs) + 1, len(normals) + 1)
    if len(positions) * span[0] * span[1] < 2**62:  # one integer key per triple: a 1-D unique, ~5x faster
        keys, inverse = np.unique((flat[:, 0] * span[0] + flat[:, 1] + 1) * span[1] + flat[:, 2] + 1,
                                  return_inverse=True)
        triples = np.column_stack([keys // span[1] // span[0], keys // span[1] % span[0] - 1, keys % span[1] - 1])
    else:
        triples, inverse = np.unique(flat, axis=0, return_inverse=True)
    faces = inverse.reshape(-1, 3).astype(np.int64)
    vertices = positions[triples[:, 0]]
    uv = uvs[triples[:, 1]] if triples[0, 1] >= 0 else None
    normal = normals[triples[:, 2]] if triples[0, 2] >= 0 else None
    return vertices, faces, normal, uv


# --------------------------------------------------------------------------
# OBJ

# Statements that describe appearance or grouping, not geometry.
_OBJ_IGNORED = {
    "mtllib": "its material libraries ({}) are not read: the scene's [materials] give the reflectance",
    "usemtl": "its material assignments are not used: the scene gives the object one material",
    "usemap": "its texture maps are not used",
    "maplib": "its texture map libraries are not read",
}
_OBJ_SILENT = {"o", "g", "lod", "bevel", "c_interp", "d_interp", "shadow_obj", "trace_obj", "mg"}
_OBJ_FREEFORM = {"vp", "cstype", "deg", "bmat", "step", "curv", "curv2", "surf", "parm", "trim", "hole",
                 "scrv", "sp", "end", "con"}


# Python's float() and int() also take other scripts' digits and underscores; files hold ASCII numbers.
# nan and inf are let through here so that the finiteness check names them.
_FLOAT = re.compile(r"[+-]?(?:(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?|nan|inf|infinity)", re.IGNORECASE | re.ASCII)
_INT = re.compile(r"[+-]?\d+", re.ASCII)


_NUMBER_RUN = re.compile(rf"(?:{_FLOAT.pattern})(?: (?:{_FLOAT.pattern}))*", re.IGNORECASE | re.ASCII)
_CORNER = {  # (has vt, has vn) -> one face corner
    (False, False): re.compile(r"[+-]?\d+", re.ASCII),
    (True, False): re.compile(r"[+-]?\d+/[+-]?\d+", re.ASCII),
    (False, True): re.compile(r"[+-]?\d+//[+-]?\d+", re.ASCII),
    (True, True): re.compile(r"[+-]?\d+/[+-]?\d+/[+-]?\d+", re.ASCII),
}
_CORNER_RUN = {k: re.compile(rf"(?:{p.pattern} )*{p.pattern}", re.ASCII) for k, p in _CORNER.items()}


def _numbers(tokens: list, line: int, keyword: str, counts: tuple) -> list:
    """The numbers of one statement, or an error naming its line."""
    if len(tokens) not in counts:
        allowed = " or ".join(str(c) for c in counts)
        raise MeshFileError(f"line {line}: '{keyword}' needs {allowed} numbers, got {len(tokens)}")
    if not all(_FLOAT.fullmatch(t) for t in tokens):
        raise MeshFileError(f"line {line}: '{keyword}' needs numbers, got {' '.join(tokens)!r}")
    return [float(t) for t in tokens]


def _integers(tokens: list, line: int, what: str) -> list:
    if not all(_INT.fullmatch(t) for t in tokens):
        raise MeshFileError(f"line {line}: {what} must be integers, got {' '.join(tokens)!r}")
    return [int(t) for t in tokens]


def _table(statements: list, lines: list, keyword: str, counts: tuple, width: int) -> np.ndarray:
    """The first ``width`` numbers of every statement -> ``(n, width)`` float64.

    All numbers are converted at once; only when that fails are the
    statements checked one by one, to name the first bad line.
    """
    if not statements:
        return np.zeros((0, width))
    sizes = np.fromiter(map(len, statements), dtype=np.int64, count=len(statements))
    tokens = [t for row in statements for t in row]
    text = " ".join(tokens)
    # float() reads exactly the ASCII numbers _FLOAT allows, once other scripts' digits and _ are excluded.
    every = None
    if np.isin(sizes, counts).all() and text.isascii() and "_" not in text:
        try:
            every = np.array(tokens, dtype=np.float64)
        except ValueError:
            pass
    if every is None:
        for row, line in zip(statements, lines):
            _numbers(row, line, keyword, counts)
    if np.all(sizes == width):
        values = every.reshape(-1, width)
    else:  # vt's v defaults to 0; v's colours or weight are dropped (and noted)
        values = np.array([t for row in statements for t in (row + ["0", "0"])[:width]], dtype=np.float64)
        values = values.reshape(-1, width)
    _finite_rows(values, {"v": "vertex", "vt": "texture coordinate", "vn": "normal"}[keyword], lines)
    return values


def _obj_indices(raw: np.ndarray, defined: np.ndarray, total: int, lines: np.ndarray, what: str) -> np.ndarray:
    """1-based (negative: relative to the ``defined`` so far) OBJ indices -> 0-based; errors name the line."""
    out = np.where(raw < 0, raw + defined, raw - 1)
    bad = (raw == 0) | (out < 0) | (out >= total)
    if bad.any():
        i = int(np.argmax(bad))
        if raw[i] == 0:
            reason = "0 is invalid (OBJ indices start at 1; negative ones count back from the last one defined)"
        elif raw[i] < 0:
            reason = f"{raw[i]} reaches before the first one ({defined[i]} defined before this line)"
        else:
            reason = f"{raw[i]} is beyond the {total} in the file"
        raise MeshFileError(f"line {lines[i]}: {what} index {reason}")
    return out


def _read_obj(data: bytes) -> MeshData:
    text = data.decode("utf-8", errors="surrogateescape")
    rows = {"v": ([], []), "vt": ([], []), "vn": ([], [])}
    faces, face_lines, face_defined = [], [], []
    counts, mtllibs, notes = {"l": 0, "p": 0, "s": 0}, [], []
    pending, number = "", 0
    for count, line in enumerate(text.splitlines(), start=1):
        if line.endswith("\\"):  # continued on the next line; errors name the statement's first line
            pending, number = pending + line[:-1] + " ", number if pending else count
            continue
        if pending:
            line, pending = pending + line, ""
        else:
            number = count
        tokens = (line.partition("#")[0] if "#" in line else line).split()
        if not tokens:
            continue
        keyword = tokens[0]
        if keyword in rows:
            rows[keyword][0].append(tokens[1:])
            rows[keyword][1].append(number)
        elif keyword == "f":
            if len(tokens) < 4:
                raise MeshFileError(f"line {number}: a face needs at least 3 corners, got {len(tokens) - 1}")
            faces.append(tokens[1:])
            face_lines.append(number)
            face_defined.append((len(rows["v"][0]), len(rows["vt"][0]), len(rows["vn"][0])))
        elif keyword in counts:
            counts[keyword] += 1
        elif keyword == "mtllib":
            mtllibs.append(" ".join(tokens[1:]))
        elif keyword in _OBJ_IGNORED:
            if _OBJ_IGNORED[keyword] not in notes:
                notes.append(_OBJ_IGNORED[keyword])
        elif keyword in _OBJ_FREEFORM:
            raise MeshFileError(f"line {number}: free-form geometry ('{keyword}') is not supported; "
                                "only polygonal faces ('f') are")
        elif keyword not in _OBJ_SILENT:
            raise MeshFileError(f"line {number}: unknown statement {keyword!r}")
    if not faces:
        raise MeshFileError("has no faces ('f' statements)")
    positions = _table(*rows["v"], "v", (3, 4, 6, 7), 3)
    texcoords = _table(*rows["vt"], "vt", (1, 2, 3), 2)
    normals = _table(*rows["vn"], "vn", (3,), 3)

    first = faces[0][0]
    layout = ("/" in first and first.split("/")[1] != "", first.count("/") == 2)
    sizes = np.fromiter(map(len, faces), dtype=np.int64, count=len(faces))
    corners = [c for face in faces for c in face]
    lines = np.repeat(np.asarray(face_lines), sizes)
    if not _CORNER_RUN[layout].fullmatch(" ".join(corners)):
        forms = {(False, False): "v", (True, False): "v/vt", (False, True): "v//vn", (True, True): "v/vt/vn"}
        for corner, line in zip(corners, lines):
            if not _CORNER[layout].fullmatch(corner):
                raise MeshFileError(f"line {line}: face corner {corner!r} is not of the form "
                                    f"{forms[layout]} that the first face uses (every corner must give "
                                    "the same: v, v/vt, v//vn or v/vt/vn, with integer indices)")
    width = 1 + layout[0] + layout[1]
    raw = np.array(" ".join(corners).replace("/", " ").split(), dtype=np.int64).reshape(-1, width)
    defined = np.repeat(np.asarray(face_defined, dtype=np.int64), sizes, axis=0)
    index = np.full((len(raw), 3), -1, dtype=np.int64)
    columns = [(0, positions, "vertex")] + [(k, table, what) for k, table, what, used in (
        (1, texcoords, "texture coordinate", layout[0]), (2, normals, "normal", layout[1])) if used]
    for j, (k, table, what) in enumerate(columns):
        index[:, k] = _obj_indices(raw[:, j], defined[:, k], len(table), lines, what)
    # Fan triangulation of every polygon: corners (0, i, i + 1) of each.
    start = np.cumsum(sizes) - sizes
    polygon = np.repeat(np.arange(len(sizes)), sizes - 2)
    step = np.arange(len(polygon)) - np.repeat(np.cumsum(sizes - 2) - (sizes - 2), sizes - 2) + 1
    triangles = np.stack([start[polygon], start[polygon] + step, start[polygon] + step + 1], axis=1)

    if mtllibs:
        notes.insert(0, _OBJ_IGNORED["mtllib"].format(", ".join(repr(m) for m in mtllibs)))
    if counts["l"] or counts["p"]:
        notes.append(f"its {counts['l']} line and {counts['p']} point statements are ignored "
                     "(only faces are rendered)")
    if counts["s"] and not layout[1]:
        notes.append("its smoothing groups are ignored: vertex normals are area-weighted "
                     "over all faces sharing a vertex")
    extra = sum(len(t) > 3 for t in rows["v"][0])
    if extra:
        notes.append(f"the colours or weights of {extra} vertices are ignored")
    third = sum(len(t) == 3 and float(t[2]) != 0.0 for t in rows["vt"][0])
    if third:
        notes.append(f"the third texture coordinate (w) of {third} 'vt' statements is ignored")
    vertices, faces, vn, vt = _corner_vertices(index[triangles], positions, texcoords, normals)
    return MeshData(vertices, faces, vn, vt, tuple(notes))


# --------------------------------------------------------------------------
# OFF (Geomview: vertex lines "x y z [nx ny nz] [colour] [s t]" as the header says)

_OFF_HEADER = re.compile(r"(ST)?(C)?(N)?OFF")

def _read_off(data: bytes) -> MeshData:
    lines = [(n, line.split("#", 1)[0].split())
             for n, line in enumerate(data.decode("utf-8", errors="surrogateescape").splitlines(), start=1)]
    lines = [(n, tokens) for n, tokens in lines if tokens]
    if not lines:
        raise MeshFileError("is empty")
    number, tokens = lines[0]
    header = tokens[0]
    prefix = _OFF_HEADER.fullmatch(header)
    if prefix is None or "BINARY" in tokens:
        raise MeshFileError(f"line {number}: header {header!r} is not one of OFF, NOFF, COFF, STOFF "
                            "and their combinations (ASCII only)")
    rest = tokens[1:] or (lines[1][1] if len(lines) > 1 else [])
    start = 1 if tokens[1:] else 2
    if len(rest) < 2:
        raise MeshFileError(f"line {lines[start - 1][0]}: expected the vertex and face counts")
    n_vertices, n_faces = _integers(rest[:2], lines[start - 1][0], "the vertex and face counts")
    if n_vertices < 0 or n_faces < 0 or start + n_vertices + n_faces > len(lines):
        raise MeshFileError(f"announces {n_vertices} vertices and {n_faces} faces, but has "
                            f"{len(lines) - start} data lines")
    has_st, has_c, has_n = (bool(g) for g in prefix.groups())
    width = 3 + 3 * has_n + 2 * has_st
    rows, row_lines = [], []
    for number, tokens in lines[start:start + n_vertices]:
        # Colours (4 numbers, or 3, or 1 index) sit between the normal and the UV.
        if has_c:
            tokens = tokens[: 3 + 3 * has_n] + (tokens[len(tokens) - 2:] if has_st else [])
        rows.append(_numbers(tokens, number, "vertex", (width,)))
        row_lines.append(number)
    values = np.asarray(rows, dtype=np.float64).reshape(-1, width)
    _finite_rows(values, "vertex", row_lines)
    triangles, extra = [], 0
    for number, tokens in lines[start + n_vertices:start + n_vertices + n_faces]:
        k = _integers(tokens[:1], number, "a face's corner count")[0]
        polygon = _integers(tokens[1:1 + max(k, 0)], number, "face indices")
        if k < 3 or len(polygon) < k:
            raise MeshFileError(f"line {number}: a face needs at least 3 corners and as many indices as its count")
        if min(polygon) < 0 or max(polygon) >= n_vertices:
            raise MeshFileError(f"line {number}: face index out of range [0, {n_vertices})")
        extra += len(tokens) > 1 + k
        triangles.extend(_fan(polygon))
    if not triangles:
        raise MeshFileError("has no faces")
    notes = []
    if has_c:
        notes.append("its vertex colours are ignored")
    if extra:
        notes.append(f"the colours of {extra} faces are ignored")
    normals = values[:, 3:6] if has_n else None
    uvs = values[:, width - 2:] if has_st else None
    return MeshData(values[:, :3], np.asarray(triangles, dtype=np.int64), normals, uvs, tuple(notes))


# --------------------------------------------------------------------------
# STL

_STL_BINARY = np.dtype([("normal", "<f4", 3), ("corners", "<f4", (3, 3)), ("attributes", "<u2")])


def _read_stl(data: bytes) -> MeshData:
    binary = len(data) >= 84 and len(data) == 84 + 50 * struct.unpack_from("<I", data, 80)[0]
    if binary:
        records = np.frombuffer(data, dtype=_STL_BINARY, offset=84)
        corners = _widened(records["corners"]).reshape(-1, 3)
        stored = _widened(records["normal"])
        lines = None
    else:
        corners, stored, lines, loop = [], [], [], []
        for number, line in enumerate(data.decode("utf-8", errors="surrogateescape").splitlines(), start=1):
            tokens = line.split()
            if not tokens:
                continue
            key = tokens[0].lower()
            if key == "facet":
                if len(tokens) < 2 or tokens[1].lower() != "normal":
                    raise MeshFileError(f"line {number}: expected 'facet normal nx ny nz'")
                stored.append(_numbers(tokens[2:], number, "facet normal", (3,)))
            elif key == "vertex":
                loop.append(_numbers(tokens[1:], number, "vertex", (3,)))
                lines.append(number)
            elif key == "endloop":
                if len(loop) != 3:
                    raise MeshFileError(f"line {number}: a facet needs 3 vertices, got {len(loop)}")
                corners.extend(loop)
                loop = []
            elif key not in ("solid", "endsolid", "outer", "endfacet"):
                raise MeshFileError(f"line {number}: unknown keyword {tokens[0]!r} (not an ASCII or binary STL)")
        if loop or len(stored) * 3 != len(corners):
            raise MeshFileError("ends inside a facet")
        corners = np.asarray(corners, dtype=np.float64).reshape(-1, 3)
        stored = np.asarray(stored, dtype=np.float64).reshape(-1, 3)
    if not len(corners):
        raise MeshFileError("has no facets")
    _finite_rows(corners, "vertex", lines)
    # STL stores each triangle on its own; corners at bit-identical positions
    # are one vertex, so that smooth (Gouraud, Phong) normals exist.
    vertices, first, inverse = np.unique(corners, axis=0, return_index=True, return_inverse=True)
    order = np.argsort(first)  # vertices in the order the file first uses them
    rank = np.empty_like(order)
    rank[order] = np.arange(len(order))
    faces = rank[inverse.reshape(-1)].reshape(-1, 3).astype(np.int64)
    tri = corners.reshape(-1, 3, 3)
    winding = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    against = int(np.sum(np.einsum("ij,ij->i", np.where(np.isfinite(stored), stored, 0.0), winding) < 0))
    notes = []
    if against:
        notes.append(f"the stored normals of {against} facets point against their vertex winding; "
                     "the winding gives the orientation")
    return MeshData(vertices[order], faces, None, None, tuple(notes))


# --------------------------------------------------------------------------
# PLY (ASCII, binary little- and big-endian)

_PLY_TYPES = {"char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1", "short": "i2", "int16": "i2",
              "ushort": "u2", "uint16": "u2", "int": "i4", "int32": "i4", "uint": "u4", "uint32": "u4",
              "float": "f4", "float32": "f4", "double": "f8", "float64": "f8"}
_PLY_FORMATS = {"ascii": None, "binary_little_endian": "<", "binary_big_endian": ">"}
_PLY_UVS = (("s", "t"), ("u", "v"), ("texture_u", "texture_v"), ("texture_s", "texture_t"))


def _ply_header(data: bytes):
    """(byte order or None for ASCII, [(name, count, [(property, type, count type or None)])], body offset, lines)."""
    end = data.find(b"end_header")
    if not data.startswith(b"ply") or end < 0:
        raise MeshFileError("no PLY header ('ply' ... 'end_header')")
    newline = data.find(b"\n", end)
    body = len(data) if newline < 0 else newline + 1
    lines = data[:end].decode("ascii", errors="replace").splitlines()
    order, elements = "missing", []
    for number, line in enumerate(lines[1:], start=2):
        t = line.split()
        if not t or t[0] in ("comment", "obj_info"):
            continue
        if t[0] == "format" and len(t) == 3 and t[1] in _PLY_FORMATS:
            order = _PLY_FORMATS[t[1]]
        elif t[0] == "element" and len(t) == 3 and _INT.fullmatch(t[2]) and int(t[2]) >= 0:
            elements.append((t[1], int(t[2]), []))
        elif t[0] == "property" and elements and (
                (len(t) == 3 and t[1] in _PLY_TYPES)
                or (len(t) == 5 and t[1] == "list" and t[2] in _PLY_TYPES and t[3] in _PLY_TYPES)):
            kind = (t[1], None) if len(t) == 3 else (t[3], t[2])
            elements[-1][2].append((t[-1], _PLY_TYPES[kind[0]], kind[1] and _PLY_TYPES[kind[1]]))
        else:
            raise MeshFileError(f"line {number}: unknown PLY header line {line.strip()!r}")
    if order == "missing":
        raise MeshFileError("has no PLY 'format' line (ascii, binary_little_endian or binary_big_endian)")
    return order, elements, body, len(lines) + 1


def _ply_ascii(text_rows: list, first_line: int, name: str, count: int, props: list) -> dict:
    """One element's rows (one per line) -> {property: (count,) array, or list of arrays for lists}."""
    if len(text_rows) < count:
        raise MeshFileError(f"ends after {len(text_rows)} of its {count} '{name}' rows")
    out: dict = {p[0]: [] for p in props}
    for row, line in enumerate(text_rows[:count]):
        tokens, at, number = line.split(), 0, first_line + row
        if not _NUMBER_RUN.fullmatch(" ".join(tokens)):
            raise MeshFileError(f"line {number}: '{name}' row needs numbers, got {line.strip()!r}")
        for prop, kind, count_kind in props:
            if count_kind is None:
                values, at = tokens[at:at + 1], at + 1
            else:
                k = tokens[at] if at < len(tokens) else "-1"
                if not _INT.fullmatch(k) or int(k) < 0:
                    raise MeshFileError(f"line {number}: '{name}' list '{prop}' needs a count, got {k!r}")
                values, at = tokens[at + 1:at + 1 + int(k)], at + 1 + int(k)
            if at > len(tokens) or (kind[0] in "iu" and not all(_INT.fullmatch(v) for v in values)):
                raise MeshFileError(f"line {number}: '{name}' row does not match its properties in the header")
            out[prop].append(np.array(values, dtype=np.float64 if kind[0] == "f" else np.int64))
        if at != len(tokens):
            raise MeshFileError(f"line {number}: '{name}' row has {len(tokens) - at} numbers more than its properties")
    return {p[0]: (out[p[0]] if p[2] else np.concatenate(out[p[0]]) if count else np.zeros(0)) for p in props}


def _ply_binary(data: bytes, offset: int, order: str, name: str, count: int, props: list) -> tuple[dict, int]:
    """One element's rows from ``offset`` -> ({property: array or list of arrays}, offset after them)."""
    # Fast path: every row laid out as the first (all triangles, say): one structured read, then checked.
    fields, at = [], offset
    for prop, kind, count_kind in props:
        k = None
        if count_kind:
            if at + np.dtype(count_kind).itemsize > len(data):
                break
            k = int(np.frombuffer(data, order + count_kind, 1, at)[0])
            fields.append((f"{prop} count", order + count_kind))
            at += np.dtype(count_kind).itemsize
        fields.append((prop, order + kind, (k,)) if k is not None else (prop, order + kind))
        at += np.dtype(kind).itemsize * (1 if k is None else k)
    else:
        dtype = np.dtype(fields)
        if count * dtype.itemsize <= len(data) - offset:
            rows = np.frombuffer(data, dtype, count, offset)
            if all(np.all(rows[f"{p[0]} count"] == rows.dtype[p[0]].shape[0]) for p in props if p[2]):
                end = offset + count * dtype.itemsize
                return {p[0]: (list(rows[p[0]]) if p[2] else rows[p[0]]) for p in props}, end
        elif not any(p[2] for p in props):
            raise MeshFileError(f"ends inside its {count} '{name}' rows")
    out: dict = {p[0]: [] for p in props}
    for row in range(count):
        for prop, kind, count_kind in props:
            size = np.dtype(kind).itemsize
            k = 1
            if count_kind:
                if offset + np.dtype(count_kind).itemsize > len(data):
                    raise MeshFileError(f"ends inside '{name}' row {row} of {count}")
                k = int(np.frombuffer(data, order + count_kind, 1, offset)[0])
                offset += np.dtype(count_kind).itemsize
                if k < 0:
                    raise MeshFileError(f"'{name}' row {row}: list '{prop}' has a negative count")
            if offset + k * size > len(data):
                raise MeshFileError(f"ends inside '{name}' row {row} of {count}")
            out[prop].append(np.frombuffer(data, order + kind, k, offset))
            offset += k * size
    return {p[0]: (out[p[0]] if p[2] else np.concatenate(out[p[0]]) if count else np.zeros(0)) for p in props}, offset


def _read_ply(data: bytes) -> MeshData:
    order, elements, body, header_lines = _ply_header(data)
    values, notes = {}, []
    if order is None:
        rows = data[body:].decode("ascii", errors="replace").splitlines()
        at = 0
        for name, count, props in elements:
            values[name] = _ply_ascii(rows[at:at + count], header_lines + 1 + at, name, count, props)
            at += count
    else:
        at = body
        for name, count, props in elements:
            values[name], at = _ply_binary(data, at, order, name, count, props)
    if "vertex" not in values or not {"x", "y", "z"} <= set(values["vertex"]):
        raise MeshFileError("has no 'vertex' element with properties x, y, z")
    if "face" not in values:
        raise MeshFileError("has no 'face' element")
    vertex, face = values["vertex"], values["face"]
    column = lambda names: _widened(np.column_stack([vertex[n] for n in names]))  # noqa: E731
    vertices = column("xyz")
    _finite_rows(vertices, "vertex")
    normals = column(("nx", "ny", "nz")) if {"nx", "ny", "nz"} <= set(vertex) else None
    uv_names = next((pair for pair in _PLY_UVS if set(pair) <= set(vertex)), ())
    uvs = column(uv_names) if uv_names else None
    for what, table in (("normal", normals), ("texture coordinate", uvs)):
        if table is not None:
            _finite_rows(table, what)
    index_name = next((n for n in ("vertex_indices", "vertex_index") if n in face), None)
    if index_name is None or not isinstance(face[index_name], list):
        raise MeshFileError("has no face list property 'vertex_indices'")
    polygons = [np.asarray(p, dtype=np.int64) for p in face[index_name]]
    sizes = np.fromiter(map(len, polygons), dtype=np.int64, count=len(polygons))
    if not len(polygons):
        raise MeshFileError("has no faces")
    if sizes.min() < 3:
        raise MeshFileError(f"face {int(np.argmax(sizes < 3))} has {sizes.min()} corners; a face needs at least 3")
    flat = np.concatenate(polygons)
    if flat.min() < 0 or flat.max() >= len(vertices):
        raise MeshFileError(f"has face indices outside [0, {len(vertices)})")
    start = np.cumsum(sizes) - sizes
    polygon = np.repeat(np.arange(len(sizes)), sizes - 2)
    step = np.arange(len(polygon)) - np.repeat(np.cumsum(sizes - 2) - (sizes - 2), sizes - 2) + 1
    triangles = np.stack([start[polygon], start[polygon] + step, start[polygon] + step + 1], axis=1)
    faces = flat[triangles]
    used = {"x", "y", "z", *uv_names} | ({"nx", "ny", "nz"} if normals is not None else set())
    if "texcoord" in face:  # per-corner UVs (2 numbers a corner): corners with equal UVs share a vertex
        corner_uvs = [np.asarray(t, dtype=np.float64) for t in face["texcoord"]]
        if any(len(t) != 2 * k for t, k in zip(corner_uvs, sizes)):
            raise MeshFileError("has a face whose 'texcoord' list is not 2 numbers per corner")
        table = _widened(np.concatenate(corner_uvs).reshape(-1, 2))
        _finite_rows(table, "texture coordinate")
        if uvs is not None:
            notes.append("its per-vertex texture coordinates are not used: the faces' texcoord lists are")
        table, uv_index = np.unique(table, axis=0, return_inverse=True)
        corners = np.stack([flat, uv_index.reshape(-1), flat if normals is not None else np.full_like(flat, -1)], 1)
        vertices, faces, normals, uvs = _corner_vertices(
            corners[triangles], vertices, table, normals if normals is not None else np.zeros((0, 3)))
    unused = sorted(set(vertex) - used)
    if unused:
        notes.append(f"its vertex properties {', '.join(unused)} are not used")
    extra = sorted(set(face) - {index_name, "texcoord"})
    if extra:
        notes.append(f"its face properties {', '.join(extra)} are not used")
    others = [name for name in values if name not in ("vertex", "face")]
    if others:
        notes.append(f"its elements {', '.join(others)} are ignored (only faces are rendered)")
    return MeshData(vertices, faces, normals, uvs, tuple(notes))


# --------------------------------------------------------------------------
# glTF 2.0 (.gltf with its buffers, or .glb)

_GLTF_COMPONENTS = {5120: "i1", 5121: "u1", 5122: "<i2", 5123: "<u2", 5125: "<u4", 5126: "<f4"}
_GLTF_WIDTH = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4}
_GLTF_MODES = {0: "point", 1: "line", 2: "line-loop", 3: "line-strip"}


class _Gltf:
    """One glTF document and its buffers, read on demand."""

    def __init__(self, doc: dict, binary: bytes | None, folder: Path, limit: int) -> None:
        self.doc, self.binary, self.folder, self.limit = doc, binary, folder, limit
        self.buffers: dict[int, bytes] = {}

    def _list(self, key: str) -> list:
        value = self.doc.get(key, [])
        if not isinstance(value, list):
            raise MeshFileError(f"glTF '{key}' must be an array")
        return value

    def item(self, key: str, index) -> dict:
        items = self._list(key)
        if not isinstance(index, int) or isinstance(index, bool) or not 0 <= index < len(items):
            raise MeshFileError(f"glTF {key} index {index!r} is out of range [0, {len(items)})")
        if not isinstance(items[index], dict):
            raise MeshFileError(f"glTF {key}[{index}] must be an object")
        return items[index]

    def buffer(self, index: int) -> bytes:
        if index not in self.buffers:
            entry = self.item("buffers", index)
            uri = entry.get("uri")
            if uri is None:
                if index != 0 or self.binary is None:
                    raise MeshFileError(f"glTF buffers[{index}] has no uri and there is no GLB binary chunk")
                data = self.binary
            elif not isinstance(uri, str):
                raise MeshFileError(f"glTF buffers[{index}].uri must be a string")
            elif uri.startswith("data:"):
                head, _, payload = uri.partition(",")
                if not head.endswith(";base64"):
                    raise MeshFileError(f"glTF buffers[{index}]: only base64 data URIs are supported")
                try:
                    data = base64.b64decode(payload, validate=True)
                except ValueError:
                    raise MeshFileError(f"glTF buffers[{index}]: invalid base64 data") from None
            else:
                name = Path(urllib.parse.unquote(uri))
                # Only files beside the glTF: a document must not reach elsewhere on the machine.
                if name.is_absolute() or ".." in name.parts or "://" in uri:
                    raise MeshFileError(f"glTF buffers[{index}].uri {uri!r} must name a file in the glTF's folder")
                try:
                    data = read_regular_file(self.folder / name, self.limit)
                except MeshFileError as exc:
                    raise MeshFileError(f"glTF buffer file {uri!r} {exc}") from None
                except OSError as exc:
                    raise MeshFileError(f"cannot read glTF buffer file {uri!r}: {exc.strerror or exc}") from None
            length = entry.get("byteLength")
            if not isinstance(length, int) or length > len(data):
                raise MeshFileError(f"glTF buffers[{index}] holds {len(data)} bytes, not byteLength {length!r}")
            self.buffers[index] = data[:length]
        return self.buffers[index]

    def accessor(self, index, what: str, widths: tuple, floats_only: bool = False) -> np.ndarray:
        """Accessor ``index`` as float64 ``(count, width)`` (normalized integers scaled to [0, 1] or [-1, 1])."""
        acc = self.item("accessors", index)
        label = f"glTF accessor {index} ({what})"
        if "sparse" in acc:
            raise MeshFileError(f"{label}: sparse accessors are not supported")
        if "bufferView" not in acc:
            raise MeshFileError(f"{label} has no bufferView")
        width = _GLTF_WIDTH.get(acc.get("type"))
        dtype = _GLTF_COMPONENTS.get(acc.get("componentType"))
        if width not in widths or dtype is None or (floats_only and dtype != "<f4"):
            raise MeshFileError(f"{label} has type {acc.get('type')!r} of component {acc.get('componentType')!r}")
        dtype = np.dtype(dtype)
        view = self.item("bufferViews", acc["bufferView"])
        buffer = self.buffer(view.get("buffer"))
        start = view.get("byteOffset", 0) + acc.get("byteOffset", 0)
        count = acc.get("count")
        element = dtype.itemsize * width
        stride = view.get("byteStride", element)
        end = start + view.get("byteLength", 0) - acc.get("byteOffset", 0)
        if (not isinstance(count, int) or count < 0 or not isinstance(stride, int) or stride < element
                or start < 0 or end > len(buffer) or (count and start + (count - 1) * stride + element > end)):
            raise MeshFileError(f"{label} lies outside its buffer view")
        raw = np.ndarray((count, width), dtype=dtype, buffer=buffer, offset=start, strides=(stride, dtype.itemsize))
        out = _widened(raw)
        if dtype.kind in "iu" and acc.get("normalized", False):
            top = float(np.iinfo(dtype).max)
            out = np.maximum(out / top, -1.0)
        return out

    def indices(self, index, n_vertices: int) -> np.ndarray:
        acc = self.item("accessors", index)
        if acc.get("componentType") not in (5121, 5123, 5125):
            raise MeshFileError(f"glTF accessor {index} (indices) must hold unsigned integers")
        values = self.accessor(index, "indices", (1,)).ravel().astype(np.int64)
        if len(values) and (values.max() >= n_vertices):
            raise MeshFileError(f"glTF accessor {index} (indices) has indices outside [0, {n_vertices})")
        return values


def _prescaled_columns(a: np.ndarray) -> np.ndarray:
    """``a`` divided by its largest magnitude: same directions, no overflow in products of its entries."""
    big = np.abs(a).max()
    return a / big if big > 0 else a


def _node_matrix(node: dict, index: int) -> np.ndarray:
    """The node's local 4 x 4 transform (``matrix``, or translation, rotation, scale)."""
    try:
        if "matrix" in node:
            m = np.asarray(node["matrix"], dtype=np.float64).reshape(4, 4).T  # stored column-major
        else:
            t = np.asarray(node.get("translation", [0, 0, 0]), dtype=np.float64).reshape(3)
            x, y, z, w = np.asarray(node.get("rotation", [0, 0, 0, 1]), dtype=np.float64).reshape(4)
            s = np.asarray(node.get("scale", [1, 1, 1]), dtype=np.float64).reshape(3)
            if not np.all(np.isfinite([x, y, z, w])):
                raise MeshFileError(f"glTF nodes[{index}] has a transform that is not finite")
            rotation = np.array([
                [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
            ])
            m = np.eye(4)
            m[:3, :3] = rotation * s
            m[:3, 3] = t
    except (TypeError, ValueError):
        raise MeshFileError(f"glTF nodes[{index}] has a malformed transform") from None
    if not np.all(np.isfinite(m)):
        raise MeshFileError(f"glTF nodes[{index}] has a transform that is not finite")
    return m


def _gltf_primitive(gltf: _Gltf, prim: dict, where: str, notes: list):
    """One triangle primitive -> (vertices, faces, normals or None, uvs or None); None for points and lines."""
    mode = prim.get("mode", 4)
    if mode in _GLTF_MODES:
        notes.append(f"{where} is a {_GLTF_MODES[mode]} primitive, ignored (only triangles are rendered)")
        return None
    if mode not in (4, 5, 6):
        raise MeshFileError(f"{where} has an unknown mode {mode!r}")
    attributes = prim.get("attributes", {})
    if "POSITION" not in attributes:
        raise MeshFileError(f"{where} has no POSITION attribute")
    vertices = gltf.accessor(attributes["POSITION"], "POSITION", (3,), floats_only=True)
    normals = gltf.accessor(attributes["NORMAL"], "NORMAL", (3,), floats_only=True) if "NORMAL" in attributes else None
    uvs = gltf.accessor(attributes["TEXCOORD_0"], "TEXCOORD_0", (2,)) if "TEXCOORD_0" in attributes else None
    for name, values in (("POSITION", vertices), ("NORMAL", normals), ("TEXCOORD_0", uvs)):
        if values is not None:
            if len(values) != len(vertices):
                raise MeshFileError(f"{where}: {name} has {len(values)} items for {len(vertices)} vertices")
            _finite_rows(values, f"{where} {name}")
    if uvs is not None:
        uvs = np.column_stack([uvs[:, 0], 1.0 - uvs[:, 1]])  # glTF's origin is the upper left
    unused = sorted(k for k in attributes if k not in ("POSITION", "NORMAL", "TEXCOORD_0"))
    if unused:
        notes.append(f"{where}: attributes {', '.join(unused)} are not used "
                     "(tangents come from TEXCOORD_0, reflectance from the scene)")
    if prim.get("targets"):
        notes.append(f"{where}: morph targets are ignored (the base shape is rendered)")
    order = (gltf.indices(prim["indices"], len(vertices)) if "indices" in prim
             else np.arange(len(vertices), dtype=np.int64))
    if mode == 4:
        if len(order) % 3:
            raise MeshFileError(f"{where} has {len(order)} indices, not a multiple of 3")
        faces = order.reshape(-1, 3)
    elif len(order) < 3:
        faces = np.zeros((0, 3), dtype=np.int64)
    elif mode == 5:  # strip: every other triangle reversed to keep the winding
        k = np.arange(len(order) - 2)
        faces = np.column_stack([order[k], order[k + 1 + k % 2], order[k + 2 - k % 2]])
    else:  # fan
        faces = np.column_stack([np.full(len(order) - 2, order[0]), order[1:-1], order[2:]])
    return vertices, faces, normals, uvs


def _read_gltf(data: bytes, folder: Path, glb: bool, limit: int) -> MeshData:
    binary = None
    if glb:
        if len(data) < 20 or data[:4] != b"glTF":
            raise MeshFileError("is not a GLB file (no 'glTF' header)")
        version, length = struct.unpack_from("<II", data, 4)
        if version != 2:
            raise MeshFileError(f"is GLB version {version}; only glTF 2.0 is supported")
        chunks, offset = [], 12
        while offset + 8 <= min(length, len(data)):
            size, kind = struct.unpack_from("<II", data, offset)
            chunks.append((kind, data[offset + 8:offset + 8 + size]))
            offset += 8 + size
        if not chunks or chunks[0][0] != 0x4E4F534A:
            raise MeshFileError("has no JSON chunk first")
        text = chunks[0][1]
        binary = next((c for k, c in chunks[1:] if k == 0x004E4942), None)
    else:
        text = data
    try:
        doc = json.loads(text)
    except (ValueError, RecursionError) as exc:
        raise MeshFileError(f"has an invalid glTF JSON document: {exc}") from None
    if not isinstance(doc, dict):
        raise MeshFileError("has a glTF document that is not a JSON object")
    required = doc.get("extensionsRequired") or []
    if required:
        raise MeshFileError(f"requires glTF extensions {', '.join(map(str, required))}, which are not supported")
    gltf = _Gltf(doc, binary, folder, limit)
    if "scenes" in doc:
        roots = gltf.item("scenes", doc.get("scene", 0)).get("nodes", [])
    else:  # no scene: every node that is no other's child
        children = {c for n in gltf._list("nodes") if isinstance(n, dict) for c in n.get("children", [])}
        roots = [i for i in range(len(gltf._list("nodes"))) if i not in children]
    notes: list = []
    parts, used_meshes, stack, seen = [], set(), [(r, np.eye(4)) for r in reversed(roots)], set()
    while stack:
        index, parent = stack.pop()
        node = gltf.item("nodes", index)
        if index in seen:
            raise MeshFileError(f"glTF nodes[{index}] is reached twice (the node hierarchy must be a tree)")
        seen.add(index)
        with np.errstate(over="ignore", invalid="ignore"):  # checked just below, without numpy's warning
            world = parent @ _node_matrix(node, index)
        if not np.all(np.isfinite(world)):
            raise MeshFileError(f"glTF nodes[{index}]: its transform times its parents' is not finite")
        if "skin" in node:
            notes.append(f"glTF nodes[{index}]: its skin is ignored (the bind pose is rendered)")
        if "mesh" in node:
            used_meshes.add(node["mesh"])
            mesh = gltf.item("meshes", node["mesh"])
            linear = world[:3, :3]
            columns = np.linalg.norm(_prescaled_columns(linear), axis=0)
            det = np.linalg.det(_prescaled_columns(linear))
            # Singular to working precision: no inverse transpose for the normals, no orientation.
            if not abs(det) > 8 * np.finfo(np.float64).eps * np.prod(columns):
                raise MeshFileError(f"glTF nodes[{index}] has a singular transform")
            for p, prim in enumerate(mesh.get("primitives", [])):
                got = _gltf_primitive(gltf, prim, f"glTF meshes[{node['mesh']}].primitives[{p}]", notes)
                if got is None:
                    continue
                vertices, faces, normals, uvs = got
                with np.errstate(over="ignore", invalid="ignore"):  # checked once the parts are joined
                    vertices = vertices @ linear.T + world[:3, 3]
                    if normals is not None:  # (A^-T n) as rows; any length, so the prescaled A serves
                        normals = normals @ np.linalg.inv(_prescaled_columns(linear))
                if det < 0:  # a mirroring transform reverses the winding (glTF 2.0, 3.7.4)
                    faces = faces[:, ::-1]
                parts.append((vertices, faces, normals, uvs))
        stack.extend((c, world) for c in reversed(node.get("children", [])))
    skipped = len(gltf._list("meshes")) - len(used_meshes)
    if skipped > 0:
        notes.append(f"{skipped} glTF meshes are in no node of the scene, ignored")
    if "materials" in doc:
        notes.append("its materials are not used: the scene's [materials] give the reflectance")
    parts = [p for p in parts if len(p[1])]
    if not parts:
        raise MeshFileError("has no triangles in its scene")
    for k, what in ((2, "NORMAL"), (3, "TEXCOORD_0")):
        have = [p[k] is not None for p in parts]
        if any(have) and not all(have):
            raise MeshFileError(f"has primitives with and without {what}; all must have it or none")
    offsets = np.cumsum([0] + [len(p[0]) for p in parts[:-1]])
    vertices = np.concatenate([p[0] for p in parts])
    faces = np.concatenate([p[1] + o for p, o in zip(parts, offsets)])
    normals = np.concatenate([p[2] for p in parts]) if parts[0][2] is not None else None
    uvs = np.concatenate([p[3] for p in parts]) if parts[0][3] is not None else None
    _finite_rows(vertices, "transformed vertex")
    if normals is not None:
        _finite_rows(normals, "transformed normal")
    return MeshData(vertices, faces, normals, uvs, tuple(dict.fromkeys(notes)))


#: File suffixes :func:`read_mesh` reads (case-insensitive).
MESH_SUFFIXES = (".obj", ".ply", ".stl", ".off", ".glb", ".gltf")


def read_mesh(path, limit: int = MAX_MESH_BYTES) -> MeshData:
    """Read the mesh file ``path`` (format by suffix, one of :data:`MESH_SUFFIXES`).

    Parameters
    ----------
    path : str or Path
    limit : int
        Largest size in bytes of the file and of each glTF buffer file.

    Returns
    -------
    MeshData

    Raises
    ------
    MeshFileError
        If the file is not a regular file of at most ``limit`` bytes, or not
        a mesh that can be read exactly (see the module docstring).
    OSError
        If it cannot be opened.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in MESH_SUFFIXES:
        raise MeshFileError(f"has suffix {suffix!r}; allowed: {', '.join(MESH_SUFFIXES)}")
    data = read_regular_file(path, limit)
    if suffix == ".obj":
        return _read_obj(data)
    if suffix == ".off":
        return _read_off(data)
    if suffix == ".stl":
        return _read_stl(data)
    if suffix == ".ply":
        return _read_ply(data)
    return _read_gltf(data, path.parent, suffix == ".glb", limit)
