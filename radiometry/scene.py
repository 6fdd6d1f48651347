"""Scenes: a TOML file -> camera, materials, meshes, lights and render settings.

A scene file states what the scene contains and nothing else (the format is
described in ``docs/scene-format.md``). :func:`load_scene` reads one,
:func:`parse_scene` builds a :class:`Scene` from an already-parsed document.
Every problem with the input, whatever its kind, raises :class:`SceneError`
(a ``ValueError``) naming the file, the key path and what is allowed, e.g.::

    scene.toml: materials.brushed.alpha_x: must be in [0.0001, 1], got -0.2

Geometry conventions
--------------------
* Object transforms apply **scale, then rotate, then translate**:
  ``p_world = R (S p_object) + t``.
* ``rotate = [rx, ry, rz]`` in degrees is an extrinsic X-Y-Z Euler rotation:
  first about the world x axis by ``rx``, then about the world y axis by
  ``ry``, then about the world z axis by ``rz``, i.e. ``R = Rz Ry Rx``. Each
  is right-handed: a positive angle turns counter-clockwise when seen from
  the positive end of its axis (``rotate = [0, 0, 90]`` maps +x to +y).
* Positions transform by ``R S``, tangents by ``R S`` and normals by the
  inverse transpose ``(R S)^-T``, renormalized.
* Degenerate (zero-area) faces are kept, with a zero face normal, under the
  same criterion as :mod:`radiometry.rays` uses to keep them out of Embree.

Extending the light table
-------------------------
:data:`LIGHT_BUILDERS` maps a ``type`` name to a builder
``builder(table, at) -> Light``, where ``table`` is the light's TOML table
without its ``type`` key and ``at`` the :class:`KeyPath` of the table. A
builder checks its keys with :func:`read_table`, converts values with the
``read_*`` functions and constructs the light inside :func:`errors_at`, so
that the light's own ``ValueError`` gets the key path. :func:`fields_builder`
makes such a builder from a light class and a reader per key (``dome`` and
``sky`` use it); ``envmap`` has its own builder, since it takes either a
``file`` or a ``builtin`` with that built-in's options.
"""

from __future__ import annotations

import datetime
import json
import math
import re
import threading
import tomllib
import warnings
from collections.abc import Callable, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import trimesh

from . import lights as _lights
from .brdfs import BRDF, MODELS, make_brdf
from .frames import _dot3, dot, normalize
from .jit import kernel
from .lights import AmbientLight, DirectionalLight, Heuristic, InverseSquare, Light, PointLight
from .meshfiles import MESH_SUFFIXES, MeshData, MeshFileError, read_mesh, read_regular_file
from .samplers import KINDS as SAMPLERS
from .validation import as_color, as_directions, as_vectors, check_range, describe

__all__ = [
    "SceneError",
    "SceneWarning",
    "KeyPath",
    "Camera",
    "Material",
    "SceneObject",
    "RenderSettings",
    "Scene",
    "load_scene",
    "parse_scene",
    "builtin_mesh",
    "BUILTIN_MESHES",
    "MESH_SUFFIXES",
    "SHADING_MODES",
    "ESTIMATORS",
    "SAMPLERS",
    "MAX_PIXELS",
    "MAX_SCENE_BYTES",
    "MAX_MAGNITUDE",
    "LIGHT_BUILDERS",
    "fields_builder",
    "errors_at",
    "read_table",
    "read_number",
    "read_int",
    "read_bool",
    "read_str",
    "read_choice",
    "read_vector",
    "read_colour",
]

#: Accepted ``render.shading`` values. ``exact`` uses the analytic normals of
#: built-in spheres and bowls, Phong interpolation elsewhere.
SHADING_MODES = ("flat", "gouraud", "phong", "exact")
#: Accepted ``render.estimator`` values.
ESTIMATORS = ("uniform", "cosine", "brdf", "light", "mis", "auto")
#: Largest ``width * height`` of a camera (2^26, a 8192 x 8192 image).
MAX_PIXELS = 2**26
#: Largest scene (TOML) file read, in bytes (16 MiB; meshes are separate files).
MAX_SCENE_BYTES = 2**24
#: Largest magnitude of a number in a scene document. Products of a few such
#: numbers (transformed coordinates, squared distances, triangle areas) stay
#: finite in float64, so no overflow can turn a valid scene into inf or NaN.
MAX_MAGNITUDE = 1e30
#: Object scale factors lie in [1 / MAX_MAGNITUDE, MAX_MAGNITUDE], so the
#: inverse transform that carries normals stays finite too.
_MIN_SCALE = 1.0 / MAX_MAGNITUDE
# Largest vertex or UV coordinate magnitude of a mesh: squared lengths of
# edge cross products (~ (2 x 1e75)^4) stay below the float64 maximum.
_MAX_COORD = 1e75

# Same zero-area criterion as rays.py (|e1 x e2| <= 8 eps |e1| |e2|), so the
# faces flagged here are exactly those Embree never sees.
_DEGENERATE_SIN = 8 * np.finfo(np.float64).eps
# A tangent whose component in the tangent plane is below this fraction of
# its length is (numerically) parallel to the normal and carries no direction.
_TANGENT_MIN = 1e-6
# Camera up vectors within this angle (radians) of the view direction leave
# the image's horizontal axis undefined to working precision.
_UP_MIN_SIN = 1e-6


class SceneError(ValueError):
    """A scene file or document that cannot be built, with file and key path."""


class SceneWarning(UserWarning):
    """A scene was built, but something in it was repaired or a mesh file held something it does not use;
    or rendered or probed, but something in it was defaulted, left unused or cannot be shown
    (:func:`radiometry.render.render` lists these notes)."""


# --------------------------------------------------------------------------
# Key paths and the readers of TOML values

_BARE_KEY = re.compile(r"[A-Za-z0-9_-]+\Z")


@dataclass(frozen=True)
class KeyPath:
    """Where a value sits in a scene document, for error messages.

    Attributes
    ----------
    source : str
        The file (or a label such as ``"<scene>"``).
    base_dir : Path
        Folder that relative file names in the document are resolved against.
    keys : tuple of str or int
        Table keys and array indices from the root, e.g. ``("objects", 2, "mesh")``
        printed as ``objects[2].mesh``.
    """

    source: str = "<scene>"
    base_dir: Path = Path(".")
    keys: tuple = ()

    def __truediv__(self, key) -> "KeyPath":
        return KeyPath(self.source, self.base_dir, self.keys + (key,))

    def __str__(self) -> str:
        out = ""
        for key in self.keys:
            if isinstance(key, int):
                out += f"[{key}]"
            else:
                # TOML spelling: bare keys as they are, any other key quoted.
                text = key if _BARE_KEY.match(key) else json.dumps(key, ensure_ascii=False)
                out += f".{text}" if out else text
        return out

    def error(self, message: str) -> SceneError:
        """A :class:`SceneError` ``"<source>: <key path>: <message>"``."""
        where = str(self)
        return SceneError(f"{self.source}: {where}: {message}" if where else f"{self.source}: {message}")


def _show(value) -> str:
    """A value as a TOML user would recognise it, for ``got ...`` messages."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return repr(value if len(value) <= 40 else value[:37] + "...")
    if isinstance(value, Mapping):
        return "a table"
    if isinstance(value, (list, tuple)):
        return "an empty array" if not value else f"an array of {len(value)} items"
    if isinstance(value, (datetime.date, datetime.time)):
        return f"the date/time {value.isoformat()}"
    if value is None:
        return "nothing"
    if isinstance(value, int) and value.bit_length() > 64:
        # repr() of very large ints is slow and, past 4300 digits, an error.
        return f"an integer of {value.bit_length()} bits"
    text = repr(value)
    return text if len(text) <= 40 else text[:37] + "..."


def _interval(low, high, low_open, high_open) -> str:
    """``[low, high]`` notation; an infinite end is always open (``[0, inf)``)."""
    lo = "(" if low_open or low == -math.inf else "["
    hi = ")" if high_open or high == math.inf else "]"
    return f"{lo}{low:g}, {high:g}{hi}"


def read_table(value, at: KeyPath, *, required: Sequence[str] = (), optional: Sequence[str] = ()) -> dict:
    """A TOML table whose keys are all among ``required`` and ``optional``.

    Raises
    ------
    SceneError
        If ``value`` is not a table, has a key outside ``required + optional``
        (the message lists the allowed keys) or misses a required key.
    """
    if not isinstance(value, Mapping):
        raise at.error(f"must be a table, got {_show(value)}")
    allowed = tuple(required) + tuple(optional)
    for key in value:
        if not isinstance(key, str):
            raise at.error(f"keys must be strings, got {_show(key)}")
        if key not in allowed:
            raise (at / key).error(f"unknown key; allowed: {', '.join(allowed) or 'none'}")
    for key in required:
        if key not in value:
            raise (at / key).error("missing (required)")
    return dict(value)


def read_number(
    value,
    at: KeyPath,
    low: float = -math.inf,
    high: float = math.inf,
    *,
    low_open: bool = False,
    high_open: bool = False,
) -> float:
    """A finite real number (TOML integer or float) in the stated interval.

    Booleans are rejected although Python counts them as integers, and so
    are NaN and inf, which TOML allows as literals, and magnitudes above
    :data:`MAX_MAGNITUDE`.
    """
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise at.error(f"must be a number, got {_show(value)}")
    try:
        x = float(value)
    except OverflowError:
        x = math.inf
    if not math.isfinite(x):
        raise at.error(f"must be a finite number, got {_show(value)}")
    if abs(x) > MAX_MAGNITUDE:
        raise at.error(f"must have magnitude at most {MAX_MAGNITUDE:g}, got {x:g}")
    ok = (x > low if low_open else x >= low) and (x < high if high_open else x <= high)
    if not ok:
        raise at.error(f"must be in {_interval(low, high, low_open, high_open)}, got {x:g}")
    return x


def read_int(value, at: KeyPath, low: int | None = None, high: int | None = None) -> int:
    """A TOML integer (not a bool, not a float) in ``[low, high]``."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
        raise at.error(f"must be an integer, got {_show(value)}")
    value = int(value)
    if (low is not None and value < low) or (high is not None and value > high):
        if high is None:
            allowed = f">= {low}"
        elif low is None:
            allowed = f"<= {high}"
        else:
            allowed = f"in [{low}, {high}]"
        raise at.error(f"must be an integer {allowed}, got {_show(value)}")
    return value


def read_bool(value, at: KeyPath) -> bool:
    """A TOML boolean."""
    if not isinstance(value, bool):
        raise at.error(f"must be true or false, got {_show(value)}")
    return value


def read_str(value, at: KeyPath) -> str:
    """A TOML string."""
    if not isinstance(value, str):
        raise at.error(f"must be a string, got {_show(value)}")
    return value


def read_choice(value, at: KeyPath, choices: Sequence[str], what: str = "value") -> str:
    """A string among ``choices``: ``unknown <what> 'x'; allowed: a, b``."""
    text = read_str(value, at)
    if text not in choices:
        raise at.error(f"unknown {what} {text!r}; allowed: {', '.join(choices)}")
    return text


def read_vector(value, at: KeyPath, n: int = 3) -> np.ndarray:
    """An array of ``n`` finite numbers as a read-only float64 ``(n,)`` array."""
    if not isinstance(value, (list, tuple)) or len(value) != n:
        raise at.error(f"must be an array of {n} numbers, got {_show(value)}")
    arr = np.array([read_number(v, at / i) for i, v in enumerate(value)])
    arr.flags.writeable = False
    return arr


def read_colour(value, at: KeyPath):
    """A grey (number) or RGB (array of 3 numbers) value, each >= 0.

    Returns
    -------
    float, or a read-only float64 ``(3,)`` array.
    """
    if isinstance(value, (list, tuple)):
        arr = read_vector(value, at)
        for i, x in enumerate(arr):
            read_number(x, at / i, 0.0)
        return arr
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise at.error(f"must be a number or an array of 3 numbers (RGB), got {_show(value)}")
    return read_number(value, at, 0.0)


@contextmanager
def errors_at(at: KeyPath, names: Sequence[str] = (), prefix: str = ""):
    """Re-raise a ``ValueError`` or ``TypeError`` of a constructor as :class:`SceneError`.

    The lab's validation messages read ``"<prefix><name> must ..."``; when
    one starts so for one of ``names``, the error is reported at
    ``at / name`` with the name stripped, e.g. the BRDF's
    ``"ggx: alpha_x must be in ..."`` becomes
    ``"materials.brushed.alpha_x: must be in ..."``. Any other message is
    reported at ``at`` as it is. ``TypeError`` is included because a
    constructor whose signature differs from what the table provides (an
    unexpected keyword) must still fail as a scene error.
    """
    try:
        yield
    except SceneError:
        raise
    except (ValueError, TypeError) as exc:
        message = str(exc)
        for name in names:
            lead = f"{prefix}{name} "
            if message.startswith(lead + "must"):
                raise (at / name).error(message[len(lead):]) from exc
        raise at.error(message.removeprefix(prefix)) from exc


# --------------------------------------------------------------------------
# Camera, materials, render settings


def _frozen(arr: np.ndarray) -> np.ndarray:
    arr = np.array(arr, dtype=np.float64)
    arr.flags.writeable = False
    return arr


def _vector3(name: str, value) -> np.ndarray:
    arr = as_vectors(name, value)
    if arr.shape != (3,):
        raise ValueError(f"{name} must have shape (3,), got shape {arr.shape}")
    return _frozen(arr)


def _int_field(name: str, value, low: int) -> int:
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)) or value < low:
        raise ValueError(f"{name} must be an integer >= {low}, got {value!r}")
    return int(value)


def _choice_field(name: str, value, choices: Sequence[str]) -> str:
    if value not in choices:
        raise ValueError(f"{name} must be one of {', '.join(choices)}, got {value!r}")
    return value


@dataclass(frozen=True, eq=False)
class Camera:
    """A pinhole camera.

    Parameters
    ----------
    position : (3,) float
        Eye point, world units.
    look_at : (3,) float
        A point on the optical axis, world units; must differ from ``position``.
    up : (3,) float
        Up hint, world space; must not be parallel to ``look_at - position``.
        The image's vertical axis is its component orthogonal to the view
        direction.
    fov : float
        Vertical field of view in degrees, in (0, 180).
    width, height : int
        Image size in pixels, each >= 1, ``width * height <= MAX_PIXELS``.

    Notes
    -----
    Continuous pixel coordinates run with x to the right in [0, width) and
    y **down** in [0, height); pixel (0, 0) is the top-left corner of the
    image and pixel ``(i, j)`` covers ``[i, i+1) x [j, j+1)``, so its centre
    is ``(i + 0.5, j + 0.5)``. The image plane is square-pixelled: the
    horizontal field of view follows from ``fov`` and ``width / height``.
    """

    position: np.ndarray
    look_at: np.ndarray
    up: np.ndarray = (0.0, 1.0, 0.0)
    fov: float = 35.0
    width: int = 256
    height: int = 256
    _forward: np.ndarray = field(init=False, repr=False)
    _right: np.ndarray = field(init=False, repr=False)
    _vertical: np.ndarray = field(init=False, repr=False)

    def __post_init__(self):
        position = _vector3("position", self.position)
        look_at = _vector3("look_at", self.look_at)
        up = _vector3("up", self.up)
        fov = check_range("fov", self.fov, 0.0, 180.0, low_open=True, high_open=True)
        if fov.ndim:
            raise ValueError(f"fov must be a number, got {describe(fov)}")
        width = _int_field("width", self.width, 1)
        height = _int_field("height", self.height, 1)
        if width * height > MAX_PIXELS:
            raise ValueError(
                f"width * height must be at most 2^26 = {MAX_PIXELS} pixels, "
                f"got {width} * {height} = {width * height}"
            )
        view = look_at - position
        # Prescaled, so that a subnormal difference still has a length.
        view_length = np.linalg.norm(_prescaled(view[None])[0])
        if not view_length > 0:
            raise ValueError(f"look_at must differ from position, got both {describe(position)}")
        forward = _prescaled(view[None])[0] / view_length
        up_unit = as_directions("up", up)
        side = np.cross(forward, up_unit)
        if np.linalg.norm(side) < _UP_MIN_SIN:
            raise ValueError(
                f"up must not be parallel to the view direction look_at - position, "
                f"got up {describe(up)} and view direction {describe(view)}"
            )
        right = side / np.linalg.norm(side)
        for name, value in (
            ("position", position), ("look_at", look_at), ("up", up), ("fov", float(fov)),
            ("width", width), ("height", height),
            ("_forward", _frozen(forward)), ("_right", _frozen(right)),
            ("_vertical", _frozen(np.cross(right, forward))),
        ):
            object.__setattr__(self, name, value)

    @property
    def _half_extents(self) -> tuple[float, float]:
        """Half width and half height of the image plane at unit distance."""
        half_h = math.tan(math.radians(self.fov) / 2.0)
        return half_h * self.width / self.height, half_h

    def generate_rays(self, pixel_xy) -> tuple[np.ndarray, np.ndarray]:
        """Primary rays through continuous pixel coordinates.

        Parameters
        ----------
        pixel_xy : (..., 2) float
            Pixel coordinates, x right in [0, width), y down in [0, height)
            (values outside extrapolate the image plane).

        Returns
        -------
        origins : (..., 3) float
            The camera position, repeated, world units.
        directions : (..., 3) float
            Unit directions, world space.
        """
        xy = as_vectors("pixel_xy", pixel_xy, dim=2)
        half_w, half_h = self._half_extents
        d = _camera_directions(np.ascontiguousarray(xy.reshape(-1, 2)), float(self.width), float(self.height),
                               float(half_w), float(half_h), self._forward, self._right, self._vertical)
        d = d.reshape(xy.shape[:-1] + (3,))
        origins = np.broadcast_to(self.position, d.shape).copy()
        return origins, d

    def project(self, points) -> np.ndarray:
        """Continuous pixel coordinates of world points: the inverse of :meth:`generate_rays`.

        Parameters
        ----------
        points : (..., 3) float
            World points.

        Returns
        -------
        (..., 2) float
            ``(x, y)`` pixel coordinates (x right, y down). Points at or
            behind the camera plane have no image and get NaN, which
            callers must mask (``np.isnan(xy[..., 0])``).
        """
        p = as_vectors("points", points)
        d = p - self.position
        depth = dot(d, self._forward)
        front = depth > 0
        safe = np.where(front, depth, 1.0)
        half_w, half_h = self._half_extents
        x = (dot(d, self._right) / safe / half_w + 1.0) * (self.width / 2.0)
        y = (1.0 - dot(d, self._vertical) / safe / half_h) * (self.height / 2.0)
        return np.where(front[..., None], np.stack([x, y], axis=-1), np.nan)


@dataclass(frozen=True, eq=False)
class Material:
    """A named BRDF with its ambient reflectance and tangent hint.

    Parameters
    ----------
    name : str
        The name the scene file gives it (``[materials.NAME]``).
    brdf : BRDF
        Reflectance model.
    ka : float or (3,) float in [0, 1]
        Ambient reflectance k_a, multiplying the ambient lights' intensity.
    tangent : (3,) float or None
        World-space tangent hint for anisotropic models, stored unit length;
        used where an object has no tangents of its own, after projection
        onto the tangent plane. An anisotropic material without one gets
        :data:`radiometry.shading.DEFAULT_TANGENT` there, with a note.
    """

    name: str
    brdf: BRDF
    ka: float | np.ndarray = 0.0
    tangent: np.ndarray | None = None

    def __post_init__(self):
        if not isinstance(self.brdf, BRDF):
            raise ValueError(f"brdf must be a BRDF, got {self.brdf!r}")
        ka = as_color("ka", self.ka)
        check_range("ka", ka, 0.0, 1.0)
        object.__setattr__(self, "ka", _frozen(ka) if np.ndim(ka) else ka)
        if self.tangent is not None:
            object.__setattr__(self, "tangent", _frozen(as_directions("tangent", _vector3("tangent", self.tangent))))


@dataclass(frozen=True)
class RenderSettings:
    """How a scene is rendered.

    Parameters
    ----------
    spp : int
        Samples per pixel, >= 1.
    shading : {"flat", "gouraud", "phong", "exact"}
        Normal interpolation (``exact``: analytic normals of built-in
        spheres and bowls, Phong interpolation elsewhere).
    shadows : bool
        Whether shadow rays are traced.
    estimator : {"uniform", "cosine", "brdf", "light", "mis", "auto"}
        Reflected-radiance estimator for hemispherical lights.
    sampler : {"independent", "stratified", "sobol"}
        Point set driving the estimator (:mod:`radiometry.samplers`).
    seed : int
        Root seed, >= 0.
    """

    spp: int = 64
    shading: str = "phong"
    shadows: bool = True
    estimator: str = "auto"
    sampler: str = "sobol"
    seed: int = 0

    def __post_init__(self):
        object.__setattr__(self, "spp", _int_field("spp", self.spp, 1))
        _choice_field("shading", self.shading, SHADING_MODES)
        if not isinstance(self.shadows, (bool, np.bool_)):
            raise ValueError(f"shadows must be true or false, got {self.shadows!r}")
        object.__setattr__(self, "shadows", bool(self.shadows))
        _choice_field("estimator", self.estimator, ESTIMATORS)
        _choice_field("sampler", self.sampler, SAMPLERS)
        object.__setattr__(self, "seed", _int_field("seed", self.seed, 0))


# --------------------------------------------------------------------------
# Objects


def _face_geometry(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unnormalized face normals ``e1 x e2`` (|.| = 2 area) and the non-degenerate mask."""
    v0 = vertices[faces[:, 0]]
    e1 = vertices[faces[:, 1]] - v0
    e2 = vertices[faces[:, 2]] - v0
    cross = np.cross(e1, e2)
    ok = np.linalg.norm(cross, axis=1) > _DEGENERATE_SIN * np.linalg.norm(e1, axis=1) * np.linalg.norm(e2, axis=1)
    return np.where(ok[:, None], cross, 0.0), ok


def _vertex_sum(n_vertices: int, faces: np.ndarray, per_face: np.ndarray) -> np.ndarray:
    """Sum a per-face quantity ``(F, k)`` onto the face's three vertices -> ``(V, k)``."""
    index = faces.ravel()  # row-major: each face's three corners in turn
    return np.stack(
        [np.bincount(index, weights=np.repeat(col, 3), minlength=n_vertices) for col in per_face.T], axis=-1
    )


def _prescaled(v: np.ndarray) -> np.ndarray:
    """Rows divided by their largest magnitude, so that their lengths cannot overflow."""
    big = np.max(np.abs(v), axis=1, keepdims=True)
    return v / np.where(big > 0, big, 1.0)


def _repair_normals(normals, reference, faces, face_normals) -> tuple[np.ndarray, int]:
    """Unit vertex normals; zero-length ones replaced by an adjacent face normal.

    A normal counts as zero-length when it is below ``8 eps`` times
    ``reference`` (the size of what was summed into it, or 1 for given
    normals): cancellation leaves rounding noise, not a direction. A vertex
    without a non-degenerate face (unreferenced, or only in zero-area faces)
    gets +z so that every normal is unit length.
    """
    length = np.linalg.norm(normals, axis=1)
    bad = length <= _DEGENERATE_SIN * reference
    out = normals / np.where(bad, 1.0, length)[:, None]
    if bad.any():
        fallback = np.zeros_like(out)
        fallback[:, 2] = 1.0
        good = np.any(face_normals != 0.0, axis=1)
        for corner in range(3):
            fallback[faces[good, corner]] = face_normals[good]
        out[bad] = fallback[bad]
    return out, int(bad.sum())


def _uv_tangents(vertices, faces, uvs, cross, ok) -> np.ndarray:
    """Per-vertex dp/du from texture coordinates, area-weighted, ``(V, 3)``.

    Per face ``dp/du = (dv2 e1 - dv1 e2) / (du1 dv2 - du2 dv1)`` with edges
    ``e1, e2`` and UV differences ``(du1, dv1), (du2, dv2)``; each face adds
    its unit dp/du times its area to its vertices. Faces of zero area or
    with degenerate UVs add nothing.

    References
    ----------
    E. Lengyel, "Computing Tangent Space Basis Vectors for an Arbitrary
    Mesh", Terathon Software, 2001.
    """
    v0 = vertices[faces[:, 0]]
    e1 = vertices[faces[:, 1]] - v0
    e2 = vertices[faces[:, 2]] - v0
    t0 = uvs[faces[:, 0]]
    d1 = uvs[faces[:, 1]] - t0
    d2 = uvs[faces[:, 2]] - t0
    det = d1[:, 0] * d2[:, 1] - d2[:, 0] * d1[:, 1]
    uv_ok = ok & (np.abs(det) > _DEGENERATE_SIN * np.linalg.norm(d1, axis=1) * np.linalg.norm(d2, axis=1))
    dpdu = (d2[:, 1:2] * e1 - d1[:, 1:2] * e2) / np.where(uv_ok, det, 1.0)[:, None]
    area = 0.5 * np.linalg.norm(cross, axis=1)
    weighted = np.where(uv_ok[:, None], normalize(dpdu) * area[:, None], 0.0)
    return _vertex_sum(len(vertices), faces, weighted)


def _project_tangents(tangents: np.ndarray, normals: np.ndarray) -> np.ndarray:
    """Tangents made orthogonal to the unit normals and unit; zero where undefined."""
    proj = tangents - dot(tangents, normals)[:, None] * normals
    plen = np.linalg.norm(proj, axis=1)
    ok = plen > _TANGENT_MIN * np.linalg.norm(tangents, axis=1)
    return np.where(ok[:, None], proj / np.where(ok, plen, 1.0)[:, None], 0.0)


@dataclass(frozen=True, eq=False)
class SceneObject:
    """A triangle mesh in world space with its material and shading data.

    Build one with :meth:`from_arrays` (which computes the normals and
    tangents); the loader does. Arrays are read-only.

    Attributes
    ----------
    name : str
    material : int
        Index into :attr:`Scene.materials`.
    vertices : (V, 3) float64
        World-space positions (after scale, rotate, translate).
    faces : (F, 3) int64
        Vertex indices, counter-clockwise seen from the side the face
        normal points to.
    vertex_normals : (V, 3) float64
        Unit shading normals: the file's normals when it has them, otherwise
        area-weighted face normals; zero-length ones repaired (see
        :meth:`from_arrays`).
    face_normals : (F, 3) float64
        Unit geometric normals ``normalize(e1 x e2)``; zero for degenerate faces.
    tangents : (V, 3) float64 or None
        Unit tangents orthogonal to ``vertex_normals`` (zero where undefined,
        e.g. at the poles of a sphere, where the shading frame falls back),
        or None when the mesh has no parameterization: then the renderer
        uses the material's tangent hint (see :class:`Material`).
    analytic : dict or None
        The exact surface of built-in spheres and bowls with uniform scale:
        ``{"kind": kind, "center": (3,) float, "radius": float}``. For kind
        ``"sphere"`` the exact normal at a surface point ``p`` is
        ``(p - center) / radius``; for ``"sphere-inward"`` (the bowl, or a
        sphere with ``flip_normals``) it is ``(center - p) / radius``. A
        consumer that knows neither kind falls back to interpolated normals.
    """

    name: str
    material: int
    vertices: np.ndarray
    faces: np.ndarray
    vertex_normals: np.ndarray
    face_normals: np.ndarray
    tangents: np.ndarray | None = None
    analytic: dict | None = None

    @classmethod
    def from_arrays(
        cls,
        name: str,
        material: int,
        vertices,
        faces,
        *,
        normals=None,
        uvs=None,
        tangents=None,
        analytic: dict | None = None,
        label: str | None = None,
    ) -> "SceneObject":
        """Build an object from world-space arrays, computing what is missing.

        Parameters
        ----------
        name : str
        material : int
            Index into the scene's materials.
        vertices : (V, 3) float
            World-space positions; finite.
        faces : (F, 3) int
            Vertex indices, F >= 1.
        normals : (V, 3) float, optional
            Vertex normals (e.g. from the file), any length; default:
            area-weighted face normals.
        uvs : (V, 2) float, optional
            Texture coordinates; when given and ``tangents`` is not, the
            tangents are dp/du, area-weighted per vertex.
        tangents : (V, 3) float, optional
            Tangent directions, any length; projected onto each vertex's
            tangent plane and normalized here.
        analytic : dict, optional
            See the class attributes.
        label : str, optional
            How warnings name the object (default ``name``).

        Warns
        -----
        SceneWarning
            When zero-length vertex normals were replaced by an adjacent
            face normal (+z for a vertex without a non-degenerate face).

        Raises
        ------
        ValueError
            For malformed arrays (shapes, non-finite values, face indices
            out of range, no faces).
        """
        vertices = as_vectors("vertices", vertices)
        if vertices.ndim != 2:
            raise ValueError(f"vertices must have shape (V, 3), got shape {vertices.shape}")
        if len(vertices) and np.abs(vertices).max() > _MAX_COORD:
            raise ValueError(
                f"vertices must have coordinates of magnitude at most {_MAX_COORD:g}, got {np.abs(vertices).max():g}"
            )
        faces = np.asarray(faces)
        if faces.dtype.kind not in "iu" or faces.ndim != 2 or faces.shape[1] != 3:
            raise ValueError(f"faces must be integers of shape (F, 3), got {faces.dtype} of shape {faces.shape}")
        if len(faces) == 0:
            raise ValueError("faces must not be empty (a mesh needs at least one triangle)")
        if faces.min() < 0 or faces.max() >= len(vertices):
            raise ValueError(
                f"faces must index the {len(vertices)} vertices, got indices in [{faces.min()}, {faces.max()}]"
            )
        faces = faces.astype(np.int64)
        cross, ok = _face_geometry(vertices, faces)
        face_normals = normalize(cross)
        if normals is None:
            summed = _vertex_sum(len(vertices), faces, cross)
            reference = _vertex_sum(len(vertices), faces, np.linalg.norm(cross, axis=1)[:, None])[:, 0]
        else:
            summed = as_vectors("normals", normals)
            if summed.shape != vertices.shape:
                raise ValueError(f"normals must have shape {vertices.shape}, got shape {summed.shape}")
            summed = _prescaled(summed)
            reference = np.ones(len(vertices))
        vertex_normals, repaired = _repair_normals(summed, reference, faces, face_normals)
        if repaired:
            warnings.warn(
                f"{label or name}: repaired {repaired} zero-length vertex normal(s) "
                "with an adjacent face normal",
                SceneWarning,
                stacklevel=2,
            )
        if tangents is None and uvs is not None:
            uvs = as_vectors("uvs", uvs, dim=2)
            if uvs.shape != (len(vertices), 2):
                raise ValueError(f"uvs must have shape ({len(vertices)}, 2), got shape {uvs.shape}")
            if len(uvs) and np.abs(uvs).max() > _MAX_COORD:
                raise ValueError(f"uvs must have magnitude at most {_MAX_COORD:g}, got {np.abs(uvs).max():g}")
            tangents = _uv_tangents(vertices, faces, uvs, cross, ok)
        if tangents is not None:
            tangents = as_vectors("tangents", tangents)
            if tangents.shape != vertices.shape:
                raise ValueError(f"tangents must have shape {vertices.shape}, got shape {tangents.shape}")
            tangents = _frozen(_project_tangents(_prescaled(tangents), vertex_normals))
        faces.flags.writeable = False
        return cls(
            name=name,
            material=int(material),
            vertices=_frozen(vertices),
            faces=faces,
            vertex_normals=_frozen(vertex_normals),
            face_normals=_frozen(face_normals),
            tangents=tangents,
            analytic=analytic,
        )


# --------------------------------------------------------------------------
# Built-in meshes


def _latlong(thetas: np.ndarray, segments: int, north: bool, south: bool) -> tuple[np.ndarray, np.ndarray]:
    """Rings of a unit sphere at polar angles ``thetas``, optionally closed by poles.

    Vertices are ``[north pole] + rings + [south pole]``, each ring of
    ``segments`` vertices at azimuths ``2 pi j / segments`` with no seam
    duplicate. Faces are wound so that ``e1 x e2`` points outward
    (``d/dtheta x d/dphi`` is the outward normal).
    """
    phi = 2.0 * np.pi * np.arange(segments) / segments
    st, ct = np.sin(thetas)[:, None], np.cos(thetas)[:, None]
    rings = np.stack(np.broadcast_arrays(st * np.cos(phi), st * np.sin(phi), ct), axis=-1).reshape(-1, 3)
    base = 1 if north else 0
    j = np.arange(segments)
    row = base + np.arange(len(thetas))[:, None] * segments
    a, b = row + j, row + (j + 1) % segments
    parts = [np.stack([a[:-1], a[1:], b[:-1]], -1), np.stack([b[:-1], a[1:], b[1:]], -1)]
    vertices = [rings]
    if north:
        vertices.insert(0, [[0.0, 0.0, 1.0]])
        parts.append(np.stack(np.broadcast_arrays(0, a[0], b[0]), -1)[None])
    if south:
        vertices.append([[0.0, 0.0, -1.0]])
        s = base + rings.shape[0]
        parts.append(np.stack(np.broadcast_arrays(a[-1], s, b[-1]), -1)[None])
    faces = np.concatenate([p.reshape(-1, 3) for p in parts])
    return np.concatenate(vertices).astype(np.float64), faces.astype(np.int64)


def _azimuthal_tangents(vertices: np.ndarray) -> np.ndarray:
    """dp/dphi = (-y, x, 0) about the object's z axis: continuous, zero on the axis."""
    return np.stack([-vertices[:, 1], vertices[:, 0], np.zeros(len(vertices))], axis=-1)


_FLIPPED_KIND = {"sphere": "sphere-inward", "sphere-inward": "sphere"}


def _sphere_metadata(vertices, kind: str) -> dict:
    # The exact surface normals at the vertices, so Phong interpolation starts from
    # the true sphere rather than from area-weighted facet normals.
    radial = np.asarray(vertices, dtype=np.float64)
    return {
        "normals": radial if kind == "sphere" else -radial,
        "tangents": _azimuthal_tangents(vertices),
        "analytic": {"kind": kind, "center": np.zeros(3), "radius": 1.0},
    }


def _icosphere(subdivisions: int):
    mesh = trimesh.creation.icosphere(subdivisions=subdivisions, radius=1.0)
    return mesh.vertices, mesh.faces, None, _sphere_metadata(mesh.vertices, "sphere")


def _uvsphere(segments: int, rings: int):
    thetas = np.pi * np.arange(1, rings) / rings
    vertices, faces = _latlong(thetas, segments, north=True, south=True)
    return vertices, faces, None, _sphere_metadata(vertices, "sphere")


def _bowl(segments: int, rings: int):
    # The lower hemisphere from the rim (theta = pi/2, z = 0) down to the
    # south pole, wound inward: its normals point toward the centre, i.e.
    # into the bowl and up at the bottom.
    thetas = 0.5 * np.pi + 0.5 * np.pi * np.arange(rings) / rings
    vertices, faces = _latlong(thetas, segments, north=False, south=True)
    return vertices, faces[:, ::-1], None, _sphere_metadata(vertices, "sphere-inward")


def _plane(size: float, subdivisions: int):
    n = 2**subdivisions
    ticks = np.linspace(-0.5 * size, 0.5 * size, n + 1)
    x, y = np.meshgrid(ticks, ticks)
    vertices = np.stack([x.ravel(), y.ravel(), np.zeros(x.size)], axis=-1)
    corner = (np.arange(n)[:, None] * (n + 1) + np.arange(n)).ravel()
    c00, c10, c01, c11 = corner, corner + 1, corner + n + 1, corner + n + 2
    faces = np.concatenate([np.stack([c00, c10, c11], -1), np.stack([c00, c11, c01], -1)])
    uvs = vertices[:, :2] / size + 0.5
    return vertices, faces, uvs, {}


def _box(extents: np.ndarray):
    mesh = trimesh.creation.box(extents=extents)
    return mesh.vertices, mesh.faces, None, {}


def _disk(segments: int):
    phi = 2.0 * np.pi * np.arange(segments) / segments
    rim = np.stack([np.cos(phi), np.sin(phi), np.zeros(segments)], axis=-1)
    vertices = np.concatenate([np.zeros((1, 3)), rim])
    j = np.arange(segments)
    faces = np.stack([np.zeros(segments, dtype=np.int64), 1 + j, 1 + (j + 1) % segments], axis=-1)
    uvs = 0.5 * (vertices[:, :2] + 1.0)
    return vertices, faces, uvs, {}


def _int_param(low: int, high: int) -> Callable:
    return lambda value, at: read_int(value, at, low, high)


def _positive_extents(value, at: KeyPath) -> np.ndarray:
    arr = read_vector(value, at)
    for i, x in enumerate(arr):
        read_number(x, at / i, 0.0, low_open=True)
    return arr


#: Built-in meshes: name -> (builder, {parameter: (reader, default)}). Each
#: spans [-1, 1] in its local frame (the plane and box by their defaults).
BUILTIN_MESHES: dict[str, tuple[Callable, dict[str, tuple[Callable, Any]]]] = {
    "sphere": (_icosphere, {"subdivisions": (_int_param(0, 7), 4)}),
    "uvsphere": (_uvsphere, {"segments": (_int_param(3, 2048), 64), "rings": (_int_param(2, 1024), 32)}),
    "plane": (
        _plane,
        {
            "size": (lambda v, at: read_number(v, at, 0.0, low_open=True), 2.0),
            "subdivisions": (_int_param(0, 8), 0),
        },
    ),
    "box": (_box, {"extents": (_positive_extents, (2.0, 2.0, 2.0))}),
    "disk": (_disk, {"segments": (_int_param(3, 65536), 64)}),
    "bowl": (_bowl, {"segments": (_int_param(3, 2048), 64), "rings": (_int_param(1, 1024), 16)}),
}


def _builtin(kind: str, params: Mapping, at: KeyPath) -> trimesh.Trimesh:
    builder, specs = BUILTIN_MESHES[kind]
    kwargs = {}
    for key, (reader, default) in specs.items():
        kwargs[key] = reader(params[key], at / key) if key in params else default
    vertices, faces, uvs, metadata = builder(**kwargs)
    visual = trimesh.visual.TextureVisuals(uv=uvs) if uvs is not None else None
    mesh = trimesh.Trimesh(vertices=vertices, faces=faces, visual=visual, process=False)
    mesh.metadata.update(metadata)
    return mesh


def builtin_mesh(kind: str, **params) -> trimesh.Trimesh:
    """A built-in mesh in its local frame.

    Parameters
    ----------
    kind : str
        ``"sphere"`` (icosphere of radius 1; ``subdivisions`` in [0, 7],
        default 4), ``"uvsphere"`` (latitude-longitude sphere of radius 1;
        ``segments`` in [3, 2048], default 64, ``rings`` in [2, 1024],
        default 32), ``"plane"`` (square of side ``size`` > 0, default 2, in
        the xy plane facing +z, ``2**subdivisions`` cells a side,
        ``subdivisions`` in [0, 8], default 0), ``"box"`` (``extents``, default
        [2, 2, 2], centred on the origin), ``"disk"`` (radius 1 in the xy plane
        facing +z, ``segments`` in [3, 65536], default 64) or ``"bowl"`` (the
        inside of the lower half of the unit sphere, open at the top (z = 0),
        normals pointing inward and so up at the bottom; ``segments``
        default 64, ``rings`` in [1, 1024], default 16).
    **params
        The parameters of ``kind`` named above.

    Returns
    -------
    trimesh.Trimesh
        Unprocessed (vertex order kept). The plane and disk carry planar
        UVs in ``visual.uv``; the spheres and the bowl carry
        ``metadata["tangents"]`` (V, 3), the azimuthal dp/dphi
        ``(-y, x, 0)``, and ``metadata["analytic"]`` (see
        :class:`SceneObject`).

    Raises
    ------
    SceneError
        For an unknown kind or parameter, or a parameter out of range.
    """
    at = KeyPath("builtin_mesh") / kind
    if kind not in BUILTIN_MESHES:
        raise KeyPath("builtin_mesh").error(f"unknown built-in mesh {kind!r}; allowed: {', '.join(BUILTIN_MESHES)}")
    read_table(params, at, optional=tuple(BUILTIN_MESHES[kind][1]))
    return _builtin(kind, params, at)


# --------------------------------------------------------------------------
# Lights

#: A light builder: ``(table without "type", key path) -> Light``.
LightBuilder = Callable[[dict, KeyPath], Light]


def fields_builder(
    cls: type, *, required: Mapping[str, Callable] | None = None, optional: Mapping[str, Callable] | None = None
) -> LightBuilder:
    """A builder that reads each key with its reader and calls ``cls(**values)``.

    Parameters
    ----------
    cls : type
        The light class; its keyword arguments are the table's keys.
    required, optional : mapping of str -> reader
        ``reader(value, at) -> converted``, e.g. :func:`read_colour`. Keys
        absent from the table take the class's defaults.
    """
    required = dict(required or {})
    optional = dict(optional or {})

    def build(table: dict, at: KeyPath) -> Light:
        read_table(table, at, required=tuple(required), optional=tuple(optional))
        readers = {**required, **optional}
        kwargs = {key: readers[key](value, at / key) for key, value in table.items()}
        with errors_at(at, tuple(kwargs)):
            return cls(**kwargs)

    build.__doc__ = f"Build a {cls.__name__} from its scene table."
    return build


def _read_attenuation(value, at: KeyPath):
    """``"inverse-square"`` or a table ``{a, b, c}`` of :class:`~radiometry.lights.Heuristic`."""
    if isinstance(value, str):
        read_choice(value, at, ("inverse-square",), what="attenuation")
        return InverseSquare()
    if not isinstance(value, Mapping):
        raise at.error(f"must be \"inverse-square\" or a table {{ a = ..., b = ..., c = ... }}, got {_show(value)}")
    table = read_table(value, at, optional=("a", "b", "c"))
    kwargs = {key: read_number(v, at / key) for key, v in table.items()}
    with errors_at(at, tuple(kwargs)):
        return Heuristic(**kwargs)


#: Light ``type`` name -> builder. Register a new light here (see the module docstring).
LIGHT_BUILDERS: dict[str, LightBuilder] = {
    "point": fields_builder(
        PointLight,
        required={"position": read_vector},
        optional={"intensity": read_colour, "attenuation": _read_attenuation},
    ),
    "directional": fields_builder(
        DirectionalLight, required={"direction": read_vector}, optional={"irradiance": read_colour}
    ),
    "ambient": fields_builder(AmbientLight, optional={"intensity": read_colour}),
}

#: Environment map file suffixes (read by :func:`radiometry.io.load_image`).
ENVMAP_SUFFIXES = (".npy", ".pfm", ".exr", ".hdr")
#: Built-in environment maps: name -> {option: reader}.
_ENVMAP_BUILTINS: dict[str, dict[str, Callable]] = {
    "sun-sky": {
        "sun_direction": read_vector,
        "sun_angle": lambda v, at: read_number(v, at, 0.0, 90.0, low_open=True),
        "sun_radiance": read_colour,
        "sky_radiance": read_colour,
        "ground_radiance": read_colour,
        "resolution": lambda v, at: _read_resolution(v, at),
    },
}
_ENVMAP_COMMON = ("up", "rotation", "scale")


def _read_resolution(value, at: KeyPath) -> tuple[int, int]:
    """``[H, W]``, two integers in [2, 8192] (an 8192 x 8192 map is 1.6 GB of float64)."""
    if not isinstance(value, (list, tuple)) or len(value) != 2:
        raise at.error(f"must be an array of 2 integers [height, width], got {_show(value)}")
    return tuple(read_int(v, at / i, 2, 8192) for i, v in enumerate(value))


def _build_envmap(table: dict, at: KeyPath) -> Light:
    """An :class:`~radiometry.lights.EnvMapLight` from ``file = "..."`` or ``builtin = "sun-sky"``.

    ``file`` is relative to the scene file's folder. Both forms take ``up``,
    ``rotation`` (degrees about ``up``) and ``scale`` (a radiance multiplier
    > 0); ``builtin = "sun-sky"`` also takes the options of
    :meth:`~radiometry.lights.EnvMapLight.sun_sky` (``sun_angle`` in degrees).
    """
    if "file" in table and "builtin" in table:
        raise at.error("give either file or builtin, not both")
    if "file" not in table and "builtin" not in table:
        raise at.error(f"needs file = \"<image>\" ({', '.join(ENVMAP_SUFFIXES)}) or builtin = "
                       f"one of {', '.join(repr(b) for b in _ENVMAP_BUILTINS)}")
    common = {}
    if "up" in table:
        common["up"] = read_vector(table["up"], at / "up")
    if "rotation" in table:
        # Reduced exactly to (-360, 360): a huge angle would lose the map's azimuth to rounding.
        common["rotation"] = math.fmod(read_number(table["rotation"], at / "rotation"), 360.0)
    scale = read_number(table["scale"], at / "scale", 0.0, low_open=True) if "scale" in table else 1.0
    if "file" in table:
        read_table(table, at, required=("file",), optional=_ENVMAP_COMMON)
        text = read_str(table["file"], at / "file")
        path = Path(text) if Path(text).is_absolute() else at.base_dir / text
        if path.suffix.lower() not in ENVMAP_SUFFIXES:
            raise (at / "file").error(f"{text!r} is not an image; allowed suffixes: {', '.join(ENVMAP_SUFFIXES)}")
        if not path.exists() and not path.is_symlink():  # load_image names a link loop, a folder, a FIFO
            raise (at / "file").error(f"file {text!r} does not exist (looked for {path})")
        with errors_at(at / "file"):
            return _lights.EnvMapLight.from_file(path, scale=scale, **common)
    kind = read_choice(table["builtin"], at / "builtin", tuple(_ENVMAP_BUILTINS), what="built-in environment map")
    readers = _ENVMAP_BUILTINS[kind]
    read_table(table, at, required=("builtin",), optional=_ENVMAP_COMMON + tuple(readers))
    options = {key: readers[key](value, at / key) for key, value in table.items() if key in readers}
    with errors_at(at, tuple(options) + tuple(common)):
        light = _lights.EnvMapLight.sun_sky(**options, **common)
        if scale != 1.0:
            light = _lights.EnvMapLight(light.image * scale, up=light.up, rotation=light.rotation)
        return light


LIGHT_BUILDERS["dome"] = fields_builder(
    _lights.DomeLight, optional={"radiance": read_colour, "up": read_vector, "upper_only": read_bool}
)
LIGHT_BUILDERS["sky"] = fields_builder(
    _lights.SkyLight, optional={"sky": read_colour, "ground": read_colour, "up": read_vector}
)
LIGHT_BUILDERS["envmap"] = _build_envmap


# --------------------------------------------------------------------------
# The scene


@dataclass(frozen=True, eq=False)
class Scene:
    """Everything a render or probe needs.

    Attributes
    ----------
    camera : Camera or None
        None for a scene without a view (e.g. for ``probe``).
    materials : tuple of Material
        In the order the file defines them.
    objects : tuple of SceneObject
        In file order; ``Hits.geom`` of :meth:`caster` indexes this tuple.
    lights : tuple of Light
        In file order.
    render : RenderSettings
    source : Path or None
        The file the scene was loaded from.
    """

    camera: Camera | None
    materials: tuple
    objects: tuple
    lights: tuple
    render: RenderSettings = field(default_factory=RenderSettings)
    source: Path | None = None
    _caster: Any = field(default=None, init=False, repr=False)
    _lock: Any = field(default_factory=threading.Lock, init=False, repr=False)

    def __post_init__(self):
        for name in ("materials", "objects", "lights"):
            object.__setattr__(self, name, tuple(getattr(self, name)))
        for obj in self.objects:
            if not 0 <= obj.material < len(self.materials):
                raise ValueError(
                    f"objects must use materials 0..{len(self.materials) - 1}, "
                    f"got {obj.material} for {obj.name!r}"
                )

    @property
    def discrete_lights(self) -> tuple:
        """The delta lights (point and directional), which shadow rays test."""
        return tuple(light for light in self.lights if getattr(light, "is_delta", True))

    @property
    def ambient_lights(self) -> tuple:
        """The ambient terms ``I_a``."""
        return tuple(light for light in self.lights if isinstance(light, AmbientLight))

    @property
    def hemispherical_lights(self) -> tuple:
        """Lights integrated over the hemisphere (dome, sky, environment map)."""
        return tuple(
            light
            for light in self.lights
            if not getattr(light, "is_delta", True) and not isinstance(light, AmbientLight)
        )

    def material_index(self, name: str) -> int:
        """Index in :attr:`materials` of the material called ``name``.

        Raises
        ------
        KeyError
            If no material has that name.
        """
        for i, material in enumerate(self.materials):
            if material.name == name:
                return i
        raise KeyError(f"no material {name!r}; defined: {', '.join(m.name for m in self.materials) or 'none'}")

    def caster(self):
        """The :class:`~radiometry.rays.RayCaster` of the objects, built once on first use.

        Mesh ``i`` of the caster is ``objects[i]``. Imported here so that
        this module loads without Embree.
        """
        with self._lock:
            if self._caster is None:
                from .rays import RayCaster

                object.__setattr__(self, "_caster", RayCaster([(o.vertices, o.faces) for o in self.objects]))
            return self._caster


# --------------------------------------------------------------------------
# Parsing


def _euler_matrix(degrees: np.ndarray) -> np.ndarray:
    """``R = Rz Ry Rx`` of extrinsic X-Y-Z Euler angles in degrees (right-handed)."""
    cx, cy, cz = np.cos(np.radians(degrees))
    sx, sy, sz = np.sin(np.radians(degrees))
    rx = np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
    ry = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    rz = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
    return rz @ ry @ rx


def _parse_material(name: str, value, at: KeyPath) -> Material:
    if not isinstance(value, Mapping):
        raise at.error(f"must be a table, got {_show(value)}")
    if "brdf" not in value:
        raise (at / "brdf").error(f"missing (required); allowed: {', '.join(MODELS)}")
    model = read_choice(value["brdf"], at / "brdf", tuple(MODELS), what="BRDF")
    specs = MODELS[model].param_specs()
    table = read_table(value, at, required=("brdf",), optional=("ka", "tangent", *specs))
    params = {}
    for key, raw in table.items():
        if key in specs:
            spec = specs[key]
            if spec.choices is not None:
                params[key] = read_choice(raw, at / key, spec.choices)
            elif spec.rgb:
                # The model checks the range (and says what it is) itself.
                is_rgb = isinstance(raw, (list, tuple))
                params[key] = read_vector(raw, at / key) if is_rgb else read_number(raw, at / key)
            else:
                params[key] = read_number(raw, at / key)
    with errors_at(at, tuple(params), prefix=f"{model}: "):
        brdf = make_brdf(model, **params)
    if "ka" in table:
        ka = read_colour(table["ka"], at / "ka")
    else:
        ka = getattr(brdf, "kd", 0.0) if "kd" in specs else 0.0
    tangent = read_vector(table["tangent"], at / "tangent") if "tangent" in table else None
    with errors_at(at, ("ka", "tangent")):
        return Material(name=name, brdf=brdf, ka=ka, tangent=tangent)


def _read_scale(value, at: KeyPath) -> np.ndarray:
    """A uniform (number) or per-axis (3 numbers) scale, each in [1e-30, 1e30]."""
    if isinstance(value, (list, tuple)):
        arr = read_vector(value, at)
        for i, x in enumerate(arr):
            read_number(x, at / i, _MIN_SCALE)
        return arr
    return np.full(3, read_number(value, at, _MIN_SCALE))


def _resolve_mesh_file(text: str, at: KeyPath) -> Path:
    """The existing mesh file that ``text`` names, relative to ``at.base_dir``."""
    path = Path(text)
    if not path.is_absolute():
        path = at.base_dir / path
    name = _show(text)
    try:
        exists, is_dir = path.exists(), path.is_dir()
    except (OSError, ValueError) as exc:  # e.g. an over-long name
        reason = exc.strerror if isinstance(exc, OSError) and exc.strerror else str(exc)
        raise at.error(f"cannot use {name} as a file name: {reason}") from exc
    suffix = path.suffix.lower()
    if not exists:
        if suffix in MESH_SUFFIXES:
            raise at.error(f"file {name} does not exist (looked for {str(path.absolute())!r})")
        raise at.error(
            f"unknown built-in mesh {name} and no such file; built-ins: {', '.join(BUILTIN_MESHES)}; "
            f"or a path to a mesh file ({', '.join(MESH_SUFFIXES)}) relative to the scene file"
        )
    if is_dir:
        raise at.error(f"{name} is a folder, not a mesh file")
    if suffix not in MESH_SUFFIXES:
        raise at.error(f"{name} is not a mesh file; allowed suffixes: {', '.join(MESH_SUFFIXES)}")
    if not path.is_file():  # a FIFO or device (e.g. a link to /dev/zero) would block or never end
        raise at.error(f"{name} is not a regular file")
    return path


def _load_mesh_file(path: Path, text: str, at: KeyPath) -> MeshData:
    """The arrays of the mesh file ``path`` (named ``text`` in the scene)."""
    name = _show(text)
    try:
        data = read_mesh(path)
    except MeshFileError as exc:
        # Messages about the whole file start with their verb ("has no faces"), the others with where.
        whole = str(exc).startswith(("is ", "has ", "requires ", "announces ", "ends "))
        raise at.error(f"mesh file {name} {exc}" if whole else f"cannot read mesh file {name}: {exc}") from exc
    except OSError as exc:
        raise at.error(f"cannot read mesh file {name}: {exc.strerror or exc}") from exc
    except Exception as exc:  # noqa: BLE001 - trimesh's PLY parser raises whatever its steps raise
        raise at.error(f"cannot read mesh file {name}: {type(exc).__name__}: {exc}") from exc
    # Checked before the object transform multiplies them: 1e300 * scale would
    # overflow, with a floating-point warning.
    if np.abs(data.vertices).max() > _MAX_COORD:
        raise at.error(f"mesh file {name} has vertex coordinates of magnitude above {_MAX_COORD:g}")
    return data


_OBJECT_KEYS = ("name", "translate", "scale", "rotate", "flip_normals")


def _parse_object(value, at: KeyPath, material_names: Sequence[str]) -> SceneObject:
    if not isinstance(value, Mapping):
        raise at.error(f"must be a table, got {_show(value)}")
    if "mesh" not in value:
        raise (at / "mesh").error(f"missing (required); built-ins: {', '.join(BUILTIN_MESHES)}, or a mesh file path")
    kind = read_str(value["mesh"], at / "mesh")
    # The mesh is checked first: its kind decides which other keys are allowed,
    # and a mistyped built-in name is the likelier error than its parameters.
    builtin = kind in BUILTIN_MESHES
    path = None if builtin else _resolve_mesh_file(kind, at / "mesh")
    params = tuple(BUILTIN_MESHES[kind][1]) if builtin else ()
    table = read_table(value, at, required=("mesh", "material"), optional=_OBJECT_KEYS + params)
    material_name = read_str(table["material"], at / "material")
    if material_name not in material_names:
        defined = ", ".join(material_names) or "none (define one with a [materials.NAME] table)"
        raise (at / "material").error(f"unknown material {material_name!r}; defined: {defined}")
    name = read_str(table["name"], at / "name") if "name" in table else str(at)
    translate = read_vector(table["translate"], at / "translate") if "translate" in table else np.zeros(3)
    scale = _read_scale(table["scale"], at / "scale") if "scale" in table else np.ones(3)
    rotate = read_vector(table["rotate"], at / "rotate") if "rotate" in table else np.zeros(3)
    flip = read_bool(table["flip_normals"], at / "flip_normals") if "flip_normals" in table else False

    label = f"{at.source}: {at}" + (f" ({name!r})" if "name" in table else "")
    if builtin:
        mesh = _builtin(kind, {k: table[k] for k in params if k in table}, at)
        metadata = mesh.metadata
        normals, uvs = metadata.get("normals"), getattr(mesh.visual, "uv", None)
        vertices, faces = mesh.vertices, mesh.faces
    else:
        data = _load_mesh_file(path, kind, at / "mesh")
        for note in data.notes:
            warnings.warn(f"{label}: mesh file {_show(kind)}: {note}", SceneWarning, stacklevel=4)
        metadata, normals, uvs, vertices, faces = {}, data.normals, data.uvs, data.vertices, data.faces
    linear = _euler_matrix(rotate) * scale  # R @ diag(scale)
    vertices = np.asarray(vertices, dtype=np.float64) @ linear.T + translate
    faces = np.asarray(faces)
    uvs = None if uvs is None else np.asarray(uvs, dtype=np.float64)
    tangents = metadata["tangents"] @ linear.T if "tangents" in metadata else None
    if normals is not None:
        normals = _prescaled(normals) @ np.linalg.inv(linear)  # n' = (R S)^-T n, as rows
    analytic = None
    if "analytic" in metadata and np.all(scale == scale[0]):
        source = metadata["analytic"]
        analytic = {
            "kind": _FLIPPED_KIND[source["kind"]] if flip else source["kind"],
            "center": _frozen(linear @ source["center"] + translate),
            "radius": float(source["radius"] * scale[0]),
        }
    if flip:
        faces = faces[:, ::-1]
        normals = None if normals is None else -normals
    with errors_at(at / "mesh"):
        return SceneObject.from_arrays(
            name, material_names.index(material_name), vertices, faces,
            normals=normals, uvs=uvs, tangents=tangents, analytic=analytic, label=label,
        )


def _parse_light(value, at: KeyPath) -> Light:
    if not isinstance(value, Mapping):
        raise at.error(f"must be a table, got {_show(value)}")
    if "type" not in value:
        raise (at / "type").error(f"missing (required); allowed: {', '.join(LIGHT_BUILDERS)}")
    kind = read_choice(value["type"], at / "type", tuple(LIGHT_BUILDERS), what="light type")
    return LIGHT_BUILDERS[kind]({k: v for k, v in value.items() if k != "type"}, at)


def _parse_camera(value, at: KeyPath) -> Camera:
    table = read_table(value, at, required=("position", "look_at"), optional=("up", "fov", "width", "height"))
    kwargs = {}
    for key, raw in table.items():
        if key in ("width", "height"):
            kwargs[key] = read_int(raw, at / key)
        elif key == "fov":
            kwargs[key] = read_number(raw, at / key)
        else:
            kwargs[key] = read_vector(raw, at / key)
    with errors_at(at, tuple(kwargs)):
        return Camera(**kwargs)


def _parse_render(value, at: KeyPath) -> RenderSettings:
    readers = {
        "spp": read_int, "seed": read_int, "shadows": read_bool,
        "shading": read_str, "estimator": read_str, "sampler": read_str,
    }
    table = read_table(value, at, optional=tuple(readers))
    kwargs = {key: readers[key](raw, at / key) for key, raw in table.items()}
    with errors_at(at, tuple(kwargs)):
        return RenderSettings(**kwargs)


def _array_of_tables(doc: Mapping, key: str, root: KeyPath) -> list:
    value = doc.get(key, [])
    if not isinstance(value, list):
        raise (root / key).error(f"must be an array of tables ([[{key}]] entries), got {_show(value)}")
    return value


def _parse(doc, root: KeyPath, source_path: Path | None) -> Scene:
    doc = read_table(doc, root, optional=("camera", "materials", "objects", "lights", "render"))
    materials_doc = doc.get("materials", {})
    if not isinstance(materials_doc, Mapping):
        raise (root / "materials").error(f"must be a table of [materials.NAME] tables, got {_show(materials_doc)}")
    for name in materials_doc:
        if not isinstance(name, str):
            raise (root / "materials").error(f"material names must be strings, got {_show(name)}")
    materials = tuple(
        _parse_material(name, value, root / "materials" / name) for name, value in materials_doc.items()
    )
    names = [m.name for m in materials]
    objects = []
    for i, value in enumerate(_array_of_tables(doc, "objects", root)):
        obj = _parse_object(value, root / "objects" / i, names)
        for j, other in enumerate(objects):
            if other.name == obj.name:
                raise (root / "objects" / i / "name").error(f"duplicate object name {obj.name!r} (also objects[{j}])")
        objects.append(obj)
    lights = tuple(_parse_light(v, root / "lights" / i) for i, v in enumerate(_array_of_tables(doc, "lights", root)))
    camera = _parse_camera(doc["camera"], root / "camera") if "camera" in doc else None
    render = _parse_render(doc["render"], root / "render") if "render" in doc else RenderSettings()
    return Scene(
        camera=camera, materials=materials, objects=tuple(objects), lights=lights, render=render, source=source_path
    )


def parse_scene(doc: dict, *, base_dir: Path, source: str = "<scene>") -> Scene:
    """Build a :class:`Scene` from a parsed TOML document.

    Parameters
    ----------
    doc : dict
        The document, as :func:`tomllib.loads` returns it.
    base_dir : Path
        Folder that relative mesh file names are resolved against.
    source : str
        How error messages name the document.

    Raises
    ------
    SceneError
        For any problem with the document, naming ``source``, the key path
        and what is allowed. No other exception escapes for any input.

    Warns
    -----
    SceneWarning
        When a mesh needed repairs (zero-length vertex normals), or a mesh
        file holds what shading does not use (materials, colours, lines...).
    """
    return _parse(doc, KeyPath(source, Path(base_dir)), None)


def load_scene(path) -> Scene:
    """Read a TOML scene file; mesh file names in it are relative to its folder.

    Parameters
    ----------
    path : str or Path

    Raises
    ------
    SceneError
        If the file cannot be read, is not a regular file of at most
        :data:`MAX_SCENE_BYTES` bytes, is not valid UTF-8 TOML (the message
        gives the line and column) or describes an invalid scene.
    """
    path = Path(path)
    label = str(path)
    try:
        text = read_regular_file(path, MAX_SCENE_BYTES).decode("utf-8")
    except MeshFileError as exc:  # a FIFO or device would block or never end; a huge file is no scene
        raise SceneError(f"{label}: cannot read the scene file: it {exc}") from exc
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise SceneError(f"{label}: cannot read the scene file: {exc}") from exc
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise SceneError(f"{label}: invalid TOML: {exc}") from exc
    except ValueError as exc:  # an integer literal past Python's 4300-digit limit
        raise SceneError(f"{label}: invalid TOML: {exc}") from exc
    except RecursionError:  # arrays or inline tables nested thousands deep
        raise SceneError(f"{label}: invalid TOML: arrays or inline tables nested too deeply") from None
    return _parse(doc, KeyPath(label, path.parent), path.absolute())


@kernel
def _camera_directions(xy, width, height, half_w, half_h, forward, right, vertical):
    """Unit pinhole-camera ray directions through pixel positions ``xy`` (N, 2) -> (N, 3).

    The image plane sits at distance 1 along ``forward`` and spans
    ``[-half_w, half_w] x [-half_h, half_h]``; pixel y grows downward.
    """
    n = xy.shape[0]
    d = np.empty((n, 3))
    for i in range(n):
        sx = (2.0 * xy[i, 0] / width - 1.0) * half_w
        sy = (1.0 - 2.0 * xy[i, 1] / height) * half_h
        for k in range(3):
            d[i, k] = forward[k] + sx * right[k] + sy * vertical[k]
        length = np.sqrt(_dot3(d[i, 0], d[i, 1], d[i, 2], d[i, 0], d[i, 1], d[i, 2]))
        if length > 0.0:
            for k in range(3):
                d[i, k] = d[i, k] / length
    return d
