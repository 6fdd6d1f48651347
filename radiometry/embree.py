"""Embree 4's C API, bound with ctypes to the library that embreex ships.

embreex's ``run()`` traces one ray at a time and hands back float32 arrays
it allocates per call, which :mod:`radiometry.rays` then converted to its
float64 outputs: three passes over memory and seven temporaries per batch.
Calling Embree itself lets one compiled kernel (:mod:`radiometry.jit`) build
each ray, trace it and store the float64 result in one pass, and trace rays
in packets of 8 (``rtcIntersect8``/``rtcOccluded8``), which Embree traverses
together with SIMD. The library is the one embreex loads, so the traversal,
the build and the robust mode are those of ``embreex.rtcore_scene``; a
:class:`Scene` is what ``EmbreeScene(robust=True)`` plus one ``TriangleMesh``
per mesh would build.

Kernels take the entry points :data:`INTERSECT8` and :data:`OCCLUDED8` as
arguments (ctypes function objects, which numba calls directly and which
keep the kernels cacheable), with a :class:`Scene`'s ``handle`` and a
packet from :func:`packet`. A packet is Embree's ``RTCRayHit8`` in
structure-of-arrays form: row ``r`` of the ``(PACKET_ROWS, 8)`` block holds
field ``r`` of the 8 rays; the field rows are the ``ORG_X`` ... ``GEOM_ID``
constants below, from ``rtcore_ray.h`` of Embree 4.

References
----------
.. [1] I. Wald, S. Woop, C. Benthin, G. S. Johnson, M. Ernst, "Embree: A
   Kernel Framework for Efficient CPU Ray Tracing", ACM TOG 33(4), 2014.
.. [2] Intel, "Embree API reference", version 4: ``rtcIntersect8``,
   ``RTCRayHit8``, ``rtcSetNewGeometryBuffer``, ``RTC_SCENE_FLAG_ROBUST``.
"""

from __future__ import annotations

import ctypes
import weakref
from pathlib import Path

import numpy as np

__all__ = ["Scene", "packet", "INTERSECT8", "OCCLUDED8", "LANES", "PACKET_ROWS", "INVALID_ID"]

LANES = 8

# Rows of RTCRayHit8 (each a float32 or uint32 per lane): RTCRay8 first, then RTCHit8.
ORG_X, ORG_Y, ORG_Z, TNEAR, DIR_X, DIR_Y, DIR_Z, TIME, TFAR, MASK, RAY_ID, FLAGS = range(12)
NG_X, NG_Y, NG_Z, U, V, PRIM_ID, GEOM_ID, INST_ID = range(12, 20)
# instID (and instPrimID where the library has instance arrays) take one row
# per instance level; 8 rows beyond GEOM_ID cover every build of Embree 4.
PACKET_ROWS = INST_ID + 8
INVALID_ID = np.uint32(0xFFFFFFFF)

_ALIGN = 32  # RTCRayHit8 and the valid mask are 32-byte aligned (RTC_ALIGN(32))

# Enumerations of rtcore_common.h, rtcore_device.h, rtcore_scene.h, rtcore_geometry.h.
_DEVICE_PROPERTY_VERSION_MAJOR = 1
_SCENE_FLAG_ROBUST = 1 << 2
_GEOMETRY_TYPE_TRIANGLE = 0
_BUFFER_TYPE_INDEX, _BUFFER_TYPE_VERTEX = 0, 1
_FORMAT_UINT3, _FORMAT_FLOAT3 = 0x5003, 0x9003


def _library_path() -> Path:
    """The Embree 4 shared library bundled with the installed embreex wheel."""
    import embreex

    package = Path(embreex.__file__).resolve().parent
    places = [package.parent / "embreex.libs", package / ".dylibs", package]
    for place in places:
        found = sorted(place.glob("*embree4*"))
        if found:
            return found[0]
    raise ImportError(
        "radiometry traces rays with the Embree 4 library that embreex ships, but found none "
        f"(looked for *embree4* in {', '.join(str(p) for p in places)}); reinstall embreex: pip install 'embreex>=4.3'"
    )


_lib = ctypes.CDLL(str(_library_path()))
_ptr = ctypes.c_void_p


def _entry(name, restype, *argtypes):
    f = getattr(_lib, name)
    f.restype, f.argtypes = restype, list(argtypes)
    return f


_new_device = _entry("rtcNewDevice", _ptr, ctypes.c_char_p)
_release_device = _entry("rtcReleaseDevice", None, _ptr)
_device_error = _entry("rtcGetDeviceError", ctypes.c_int, _ptr)
_device_property = _entry("rtcGetDeviceProperty", ctypes.c_ssize_t, _ptr, ctypes.c_int)
_new_scene = _entry("rtcNewScene", _ptr, _ptr)
_set_scene_flags = _entry("rtcSetSceneFlags", None, _ptr, ctypes.c_int)
_commit_scene = _entry("rtcCommitScene", None, _ptr)
_release_scene = _entry("rtcReleaseScene", None, _ptr)
_new_geometry = _entry("rtcNewGeometry", _ptr, _ptr, ctypes.c_int)
_new_buffer = _entry(
    "rtcSetNewGeometryBuffer", _ptr, _ptr, ctypes.c_int, ctypes.c_uint, ctypes.c_int, ctypes.c_size_t, ctypes.c_size_t
)
_commit_geometry = _entry("rtcCommitGeometry", None, _ptr)
_attach_geometry = _entry("rtcAttachGeometry", ctypes.c_uint, _ptr, _ptr)
_release_geometry = _entry("rtcReleaseGeometry", None, _ptr)

# The kernels pass pointers as integers (numba has no typed void* from an
# array), which the x86-64 and AArch64 calling conventions pass alike.
_addr = ctypes.c_size_t
INTERSECT8 = _entry("rtcIntersect8", None, _addr, _addr, _addr, _addr)
"""``rtcIntersect8(valid, scene, rayhit8, args)``, all four as integer addresses (args 0: defaults)."""
OCCLUDED8 = _entry("rtcOccluded8", None, _addr, _addr, _addr, _addr)
"""``rtcOccluded8(valid, scene, ray8, args)``: a blocked lane's ``tfar`` becomes ``-inf``."""


class Scene:
    """A committed Embree scene of triangle meshes, robust mode, on its own device.

    Parameters
    ----------
    meshes : sequence of (vertices, faces)
        ``vertices (V, 3) float32``, ``faces (F, 3)`` integer indices into
        them, ``F >= 1``; geometry ``i`` is ``meshes[i]``.

    Attributes
    ----------
    handle : int
        The ``RTCScene`` pointer, for the kernels.

    Raises
    ------
    RuntimeError
        If the library is not Embree 4 or reports an error while building.
    """

    def __init__(self, meshes):
        device = _new_device(None)
        if not device:
            raise RuntimeError("Embree could not create a device (rtcNewDevice returned NULL)")
        scene = _new_scene(device)
        self._finalizer = weakref.finalize(self, _release, scene, device)
        major = _device_property(device, _DEVICE_PROPERTY_VERSION_MAJOR)
        if major != 4:
            raise RuntimeError(f"radiometry's ray kernels need Embree 4, the library embreex ships is Embree {major}")
        _set_scene_flags(scene, _SCENE_FLAG_ROBUST)
        for vertices, faces in meshes:
            geometry = _new_geometry(device, _GEOMETRY_TYPE_TRIANGLE)
            # Embree's own buffers: 16-byte vertex stride and the padding its SIMD loads need.
            vb = _new_buffer(geometry, _BUFFER_TYPE_VERTEX, 0, _FORMAT_FLOAT3, 16, len(vertices))
            ib = _new_buffer(geometry, _BUFFER_TYPE_INDEX, 0, _FORMAT_UINT3, 12, len(faces))
            _check(device, "setting geometry buffers")
            _view(vb, np.float32, (len(vertices), 4))[:, :3] = vertices
            _view(ib, np.uint32, (len(faces), 3))[:] = faces
            _commit_geometry(geometry)
            _attach_geometry(scene, geometry)
            _release_geometry(geometry)  # the scene holds its own reference
        _commit_scene(scene)
        _check(device, "building the scene")
        self.handle = int(scene)
        self._device = device


def packet() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A fresh, aligned ray packet and valid mask for one kernel call.

    The fields no query changes are set once here: ``tnear`` and ``time``
    0, every ``mask`` bit set (all geometry), ``id`` and ``flags`` 0. Embree
    writes only ``tfar`` and the hit rows, so a kernel sets per ray just
    the origin, direction, ``tfar`` and the no-hit ids.

    Returns
    -------
    rays : (PACKET_ROWS * LANES,) float32
        The ``RTCRayHit8`` block, row-major (field, lane).
    ids : (PACKET_ROWS * LANES,) uint32
        The same memory, for the integer fields.
    valid : (LANES,) int32
        The valid mask (-1 traces the lane, 0 skips it), all 0.
    """
    rays = _aligned(PACKET_ROWS * LANES, np.float32)  # zeros: tnear, time, id, flags
    ids = rays.view(np.uint32)
    ids[MASK * LANES : (MASK + 1) * LANES] = INVALID_ID
    return rays, ids, _aligned(LANES, np.int32)


def _aligned(n, dtype) -> np.ndarray:
    itemsize = np.dtype(dtype).itemsize
    raw = np.zeros(n * itemsize + _ALIGN, dtype=np.uint8)
    start = -raw.ctypes.data % _ALIGN
    return raw[start : start + n * itemsize].view(dtype)


def _view(address, dtype, shape) -> np.ndarray:
    count = int(np.prod(shape))
    ctype = np.ctypeslib.as_ctypes_type(dtype)
    return np.ctypeslib.as_array((ctype * count).from_address(address)).reshape(shape)


def _check(device, doing):
    code = _device_error(device)
    if code:
        raise RuntimeError(f"Embree reported error code {code} while {doing}")


def _release(scene, device):
    _release_scene(scene)
    _release_device(device)
