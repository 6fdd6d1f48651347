"""Files the lab writes and reads: images, JSON, atomically.

Every output goes to a temporary name in the destination folder and is then
renamed over the target (``os.replace`` is atomic on POSIX), so an
interrupted run leaves either the previous file or the new one, never a
truncated one. Each writer's temporary name is its own (``mkstemp``), so two
processes writing one file leave one whole file and no stray temporary; a
folder that several files make up together (an experiment, a fit) is held
with :func:`lock_folder` so that a second writer is refused, not interleaved.

Readers check what a file is before a library parses it, so that a wrong
file gets one line naming the problem (a symbolic-link loop, a PNG under an
``.npy`` name, a truncated OpenEXR) rather than the library's guess.
"""

from __future__ import annotations

import contextlib
import errno
import io
import json
import math
import os
import socket
import stat
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

__all__ = [
    "atomic_path",
    "write_bytes",
    "write_text",
    "write_json",
    "save_image",
    "load_image",
    "tonemap",
    "IMAGE_FORMATS",
    "LOCK_NAME",
    "FolderBusy",
    "lock_folder",
    "check_input_file",
]

IMAGE_FORMATS = (".npy", ".pfm", ".png", ".exr", ".hdr")


@contextlib.contextmanager
def atomic_path(path):
    """Yield a temporary path beside ``path``; rename it over ``path`` on success.

    On any exception the temporary file is removed and ``path`` is left as
    it was.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    # mkstemp makes the file private (0600); outputs are ordinary files, readable as usual.
    os.chmod(tmp, 0o644)
    try:
        yield Path(tmp)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


def write_bytes(path, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically, flushed to disk before the rename."""
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())


def write_text(path, text: str) -> None:
    """Write UTF-8 ``text`` to ``path`` atomically."""
    write_bytes(path, text.encode("utf-8"))


def _json_default(obj):
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, Path):
        return str(obj)
    raise TypeError(f"cannot serialize {type(obj).__name__} to JSON")


def write_json(path, data) -> None:
    """Write ``data`` as indented JSON atomically (numpy values converted).

    NaN and inf are refused (``allow_nan=False``): a results file must not
    carry a silent NaN.
    """
    write_text(path, json.dumps(data, indent=2, sort_keys=False, default=_json_default, allow_nan=False) + "\n")


#: The lock file :func:`lock_folder` keeps in the folder it holds.
LOCK_NAME = ".radiometry.lock"


class FolderBusy(RuntimeError):
    """An output folder is held by another running process (the CLI exits with ``exit_status``)."""

    exit_status = 4


# Folders this process holds (resolved paths): an inner lock_folder of one of them is a no-op.
_HELD: set[Path] = set()


@contextlib.contextmanager
def lock_folder(folder, *, note=None):
    """Hold ``folder`` (created if missing) for this process, or raise :class:`FolderBusy`.

    The lock is an exclusive ``flock`` on ``folder/.radiometry.lock``, which
    records the holder's pid, host and start time; the kernel releases the
    flock when the holder dies, so a lock file left by a killed process is
    taken over (with a note naming the dead holder) and never blocks. The
    file is removed on release. Re-entrant within one process.

    Parameters
    ----------
    folder : str or Path
    note : callable ``(str) -> None``, optional
        Told when a stale lock is taken over (default: print to stderr).

    Raises
    ------
    FolderBusy
        When another live process holds the folder; the message names it.
    """
    import fcntl

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    key = folder.resolve()
    if key in _HELD:
        yield
        return
    path = key / LOCK_NAME
    while True:
        fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = _lock_holder(fd) or "a process that has not yet written its pid"
            os.close(fd)
            raise FolderBusy(f"output folder {folder} is in use by another radiometry process ({holder}); "
                             "wait for it to finish or choose another output folder") from None
        # The previous holder may have removed the file between our open and our flock:
        # then we hold an orphan, and must lock the file that is there now.
        try:
            current = os.stat(path)
        except FileNotFoundError:
            current = None
        mine = os.fstat(fd)
        if current is not None and (current.st_ino, current.st_dev) == (mine.st_ino, mine.st_dev):
            break
        os.close(fd)
    stale = _lock_holder(fd)
    if stale:
        (note or (lambda m: print(m, file=sys.stderr, flush=True)))(
            f"note: took over the lock of {folder} left by {stale}, which exited without releasing it")
    os.ftruncate(fd, 0)
    os.pwrite(fd, f"pid {os.getpid()} on {socket.gethostname()}, since "
                  f"{time.strftime('%Y-%m-%d %H:%M:%S %Z')}\n".encode(), 0)
    _HELD.add(key)
    try:
        yield
    finally:
        _HELD.discard(key)
        # Removed while still locked, so no other process can lock this file once we let go.
        with contextlib.suppress(FileNotFoundError):
            os.unlink(path)
        os.close(fd)


def _lock_holder(fd: int) -> str:
    """The holder a lock file names (``"pid N on HOST, since ..."``), or ``""``."""
    return os.pread(fd, 512, 0).decode("utf-8", "replace").strip()


def check_input_file(path, what: str = "file") -> Path:
    """``path`` if it is an existing regular file, else a ValueError saying what it is.

    A symbolic-link loop, a broken link, a folder and a device or FIFO (which
    would block or never end) each get their own message.
    """
    path = Path(path)
    try:
        info = path.stat()
    except OSError as exc:
        if exc.errno == errno.ENOENT and path.is_symlink():
            reason = f"is a broken symbolic link (to {os.readlink(path)!r})"
        elif exc.errno == errno.ENOENT:
            reason = "does not exist"
        elif exc.errno == errno.ELOOP:
            reason = "is a loop of symbolic links"
        else:
            reason = f"cannot be opened ({exc.strerror or exc})"
        raise ValueError(f"{what} {path} {reason}") from None
    if stat.S_ISDIR(info.st_mode):
        raise ValueError(f"{what} {path} is a folder, not a file")
    if not stat.S_ISREG(info.st_mode):
        raise ValueError(f"{what} {path} is not a regular file (a device, FIFO or socket)")
    return path


def tonemap(image: np.ndarray, exposure: float = 1.0) -> np.ndarray:
    """Linear radiance ``(H, W, 3)`` to 8-bit sRGB ``(H, W, 3) uint8``.

    Clamps to [0, 1] after ``exposure`` and applies the sRGB transfer curve
    (IEC 61966-2-1).
    """
    if not (isinstance(exposure, (int, float, np.integer, np.floating)) and math.isfinite(exposure) and exposure >= 0):
        raise ValueError(f"exposure must be a finite number >= 0, got {exposure!r}")
    # A product past the float64 range is +inf, which the clip turns into white as it would
    # any value above 1: the overflow changes nothing, so it is not worth a warning.
    with np.errstate(over="ignore"):
        x = np.clip(np.asarray(image, dtype=np.float64) * exposure, 0.0, 1.0)
    srgb = np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1.0 / 2.4) - 0.055)
    return np.round(srgb * 255.0).astype(np.uint8)


def _pfm_bytes(image: np.ndarray) -> bytes:
    img = np.asarray(image, dtype="<f4")
    if img.ndim == 2:
        header = b"Pf\n"
    else:
        header = b"PF\n"
    h, w = img.shape[:2]
    # PFM stores rows bottom to top; a negative scale marks little-endian.
    return header + f"{w} {h}\n-1.0\n".encode() + np.ascontiguousarray(img[::-1]).tobytes()


def save_image(path, image: np.ndarray, *, exposure: float = 1.0) -> None:
    """Save linear radiance ``(H, W, 3)`` by the extension of ``path``.

    ``.npy`` float32 radiance, ``.pfm`` HDR (Portable Float Map), ``.exr``
    (OpenEXR, float32 RGB, ZIP compressed), ``.hdr`` (Radiance RGBE),
    ``.png`` tone-mapped sRGB preview (values clipped to [0, 1] after
    ``exposure``, as tone mapping does). Written atomically.

    Raises
    ------
    ValueError
        For NaN or inf, values beyond the float32 range every format is
        written from, negative values in ``.hdr`` (RGBE has no sign), or an
        unknown extension.
    """
    path = Path(path)
    ext = path.suffix.lower()
    raw = np.asarray(image)
    if raw.dtype.kind not in "biuf":
        raise ValueError(f"refusing to save {path}: pixels must be real numbers, got dtype {raw.dtype}")
    if not np.all(np.isfinite(raw)):
        raise ValueError(f"refusing to save {path}: the image contains NaN or inf")
    peak = float(np.max(np.abs(raw))) if raw.size else 0.0
    if peak > float(np.finfo(np.float32).max):
        raise ValueError(f"refusing to save {path}: values up to {peak:g} exceed the float32 range "
                         f"(|x| <= {float(np.finfo(np.float32).max):.4g}) images are written in")
    if ext == ".hdr" and raw.size and float(np.min(raw)) < 0.0:
        raise ValueError(f"refusing to save {path}: Radiance .hdr (RGBE) cannot store negative values "
                         f"(minimum {float(np.min(raw)):g}); use .npy, .pfm or .exr")
    img = raw.astype(np.float32)
    if ext == ".npy":
        buf = io.BytesIO()
        np.save(buf, img)
        write_bytes(path, buf.getvalue())
    elif ext == ".pfm":
        write_bytes(path, _pfm_bytes(img))
    elif ext == ".png":
        import matplotlib.image

        buf = io.BytesIO()
        matplotlib.image.imsave(buf, tonemap(img, exposure), format="png")
        write_bytes(path, buf.getvalue())
    elif ext == ".exr":
        write_bytes(path, _exr_bytes(_as_rgb(img)))
    elif ext == ".hdr":
        write_bytes(path, _rgbe_bytes(_as_rgb(img)))
    else:
        raise ValueError(f"unknown image format {ext!r} for {path}; allowed: {', '.join(IMAGE_FORMATS)}")


def _read_pfm(path: Path) -> np.ndarray:
    data = path.read_bytes()
    parts = data.split(b"\n", 3)
    if len(parts) < 4 or parts[0] not in (b"PF", b"Pf"):
        raise ValueError(f"{path} is not a PFM file")
    w, h = (int(x) for x in parts[1].split())
    if w < 1 or h < 1:
        raise ValueError(f"size {w} x {h} must be positive")
    scale = float(parts[2])
    dtype = "<f4" if scale < 0 else ">f4"
    channels = 3 if parts[0] == b"PF" else 1
    arr = np.frombuffer(parts[3], dtype=dtype, count=w * h * channels)
    arr = arr.reshape((h, w, channels) if channels == 3 else (h, w))[::-1]
    return arr.astype(np.float32)


# Leading bytes of the formats a radiance file is confused with, to name what a file is.
_SIGNATURES = (
    (b"\x93NUMPY", ".npy", "an .npy array"),
    (b"PK\x03\x04", ".npz", "a zip archive (an .npz?)"),
    (b"v/1\x01", ".exr", "an OpenEXR image"),
    (b"#?", ".hdr", "a Radiance .hdr image"),
    (b"PF", ".pfm", "a PFM image"),
    (b"Pf", ".pfm", "a PFM image"),
    (b"\x89PNG\r\n\x1a\n", ".png", "a PNG image (8-bit, not linear radiance)"),
    (b"\xff\xd8\xff", ".jpg", "a JPEG image (8-bit, not linear radiance)"),
)


def _check_signature(path: Path, ext: str) -> None:
    """Refuse a file whose first bytes are not those of the format its name says."""
    with open(path, "rb") as f:
        head = f.read(16)
    if not head:
        raise ValueError(f"{path} is empty")
    found = next(((kind, what) for magic, kind, what in _SIGNATURES if head.startswith(magic)), None)
    if found is not None and found[0] == ext:
        return
    what = found[1] if found else f"unrecognized (it starts with {head[:8]!r})"
    raise ValueError(f"{path} is not a {ext} file: its contents are {what}; "
                     f"allowed: .npy, .pfm, .exr, .hdr, each named by its own suffix")


def load_image(path) -> np.ndarray:
    """Read a linear radiance image (``.npy``, ``.pfm``, ``.exr``, ``.hdr``).

    Returns
    -------
    (H, W) or (H, W, C) float32
        The pixels as stored.

    Raises
    ------
    ValueError
        For a path that is not a regular file, contents that are not the
        format its suffix names, a truncated or corrupt file, non-real or
        non-finite pixels, or values beyond float32.
    """
    path = check_input_file(path, "image file")
    ext = path.suffix.lower()
    if ext not in (".npy", ".pfm", ".exr", ".hdr"):
        raise ValueError(f"unknown image format {ext!r} for {path}; allowed: .npy, .pfm, .exr, .hdr")
    try:
        _check_signature(path, ext)
        if ext == ".npy":
            try:
                # Memory-mapped first, so that a header claiming more data than the
                # file holds is an error rather than a huge allocation.
                img = np.load(path, allow_pickle=False, mmap_mode="r")
            except (EOFError, ValueError) as exc:  # truncated, or an array of Python objects
                raise ValueError(f"{path} is not a readable .npy file ({exc})") from None
        elif ext == ".pfm":
            try:
                img = _read_pfm(path)
            except (IndexError, ValueError) as exc:
                raise ValueError(f"{path} is not a readable PFM file ({exc})") from None
        elif ext == ".exr":
            img = _read_exr(path)
        else:
            try:
                img = _read_rgbe(path)
            except (IndexError, ValueError) as exc:
                raise ValueError(f"{path} is not a readable Radiance .hdr file ({exc})") from None
    except OSError as exc:
        raise ValueError(f"cannot read {path}: {exc.strerror or exc}") from None
    img = np.asarray(img)
    if img.dtype.kind not in "biuf":  # complex would lose its imaginary part, structured its fields
        raise ValueError(f"{path}: pixels must be real numbers, got dtype {img.dtype}")
    if img.dtype.kind == "f" and img.size:
        if not np.all(np.isfinite(img)):
            raise ValueError(f"{path} contains NaN or inf")
        peak = float(np.max(np.abs(img)))
        if peak > float(np.finfo(np.float32).max):
            raise ValueError(f"{path}: values up to {peak:g} exceed the float32 range images are read in")
    img = img.astype(np.float32)
    if not np.all(np.isfinite(img)):
        raise ValueError(f"{path} contains NaN or inf")
    return img


def _as_rgb(img: np.ndarray) -> np.ndarray:
    if img.ndim == 2:
        img = np.repeat(img[:, :, None], 3, axis=2)
    if img.ndim != 3 or img.shape[2] not in (3, 4):
        raise ValueError(f"an image must have shape (H, W) or (H, W, 3), got {img.shape}")
    return np.ascontiguousarray(img[:, :, :3], dtype=np.float32)


def _exr_bytes(img: np.ndarray) -> bytes:
    import OpenEXR

    header = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}
    fd, tmp = tempfile.mkstemp(suffix=".exr")
    os.close(fd)
    try:
        with OpenEXR.File(header, {"RGB": img}) as f:
            f.write(tmp)
        return Path(tmp).read_bytes()
    finally:
        os.unlink(tmp)


@contextlib.contextmanager
def _captured_output():
    """Collect what C libraries print to file descriptors 1 and 2 meanwhile.

    OpenEXR's C++ core prints its own diagnostics there on a corrupt file;
    caught, they become part of one error message instead of noise before it.
    Yields a list that holds the captured text (one string) on exit.
    """
    sys.stdout.flush()
    sys.stderr.flush()
    saved = [os.dup(1), os.dup(2)]
    captured = []
    with tempfile.TemporaryFile() as sink:
        os.dup2(sink.fileno(), 1)
        os.dup2(sink.fileno(), 2)
        try:
            yield captured
        finally:
            os.dup2(saved[0], 1)
            os.dup2(saved[1], 2)
            for fd in saved:
                os.close(fd)
            sink.seek(0)
            captured.append(sink.read().decode("utf-8", "replace"))


def _read_exr(path: Path) -> np.ndarray:
    import OpenEXR

    error = None
    with _captured_output() as printed:
        try:
            with OpenEXR.File(str(path)) as f:
                ch = f.channels()
                pixels = {name: np.asarray(c.pixels, dtype=np.float32) for name, c in ch.items()}
        except (OSError, RuntimeError, ValueError) as exc:
            error = exc
    said = " ".join(printed[0].split())
    if error is not None or said:
        # OpenEXR's own words for a short file ("Invalid part index '0': file has 0 parts",
        # "Unable to open ... for read") point elsewhere; what it printed says more.
        detail = said or " ".join(str(error).split())
        raise ValueError(f"{path} is truncated or not a valid OpenEXR file (OpenEXR: {detail})")
    if "RGB" in pixels:
        return pixels["RGB"]
    if "RGBA" in pixels:
        return pixels["RGBA"][:, :, :3]
    if "Y" in pixels:
        return pixels["Y"]
    raise ValueError(f"{path} has no RGB, RGBA or Y channels (found {', '.join(pixels)})")


def _rgbe_bytes(img: np.ndarray) -> bytes:
    """Radiance RGBE (Ward 1991) with flat, uncompressed scanlines."""
    h, w = img.shape[:2]
    v = img.max(axis=2).astype(np.float64)
    mant, expo = np.frexp(v)
    scale = np.where(v > 1e-32, mant * 256.0 / np.where(v > 1e-32, v, 1.0), 0.0)
    rgbe = np.zeros((h, w, 4), dtype=np.uint8)
    rgbe[:, :, :3] = np.clip(img * scale[:, :, None], 0, 255).astype(np.uint8)
    rgbe[:, :, 3] = np.where(v > 1e-32, expo + 128, 0).astype(np.uint8)
    header = f"#?RADIANCE\nFORMAT=32-bit_rle_rgbe\n\n-Y {h} +X {w}\n".encode()
    return header + rgbe.tobytes()


def _read_rgbe(path: Path) -> np.ndarray:
    """Read Radiance RGBE, flat or new-style run-length encoded scanlines."""
    data = path.read_bytes()
    end = data.find(b"\n\n")
    if not data.startswith(b"#?") or end < 0:
        raise ValueError(f"{path} is not a Radiance .hdr file")
    line_end = data.find(b"\n", end + 2)
    size = data[end + 2:line_end].split()
    if len(size) != 4 or size[0] != b"-Y" or size[2] != b"+X":
        raise ValueError(f"{path}: unsupported .hdr orientation {data[end + 2:line_end]!r}")
    h, w = int(size[1]), int(size[3])
    # Run-length encoding packs at most 127 bytes into 2: a header claiming more
    # pixels than that (or than 2^26) is corrupt and must not allocate them.
    if h < 1 or w < 1 or h * w > 2**26 or 4 * h * w > 64 * len(data):
        raise ValueError(f"size {w} x {h} does not fit a file of {len(data)} bytes")
    buf = np.frombuffer(data, dtype=np.uint8, offset=line_end + 1)
    out = np.zeros((h, w, 4), dtype=np.uint8)
    pos = 0
    for y in range(h):
        if w >= 8 and w < 32768 and len(buf) >= pos + 4 and buf[pos] == 2 and buf[pos + 1] == 2 and buf[pos + 2] < 128:
            pos += 4
            for c in range(4):
                x = 0
                while x < w:
                    count = int(buf[pos])
                    pos += 1
                    if count > 128:
                        out[y, x:x + count - 128, c] = buf[pos]
                        pos += 1
                        x += count - 128
                    else:
                        out[y, x:x + count, c] = buf[pos:pos + count]
                        pos += count
                        x += count
        else:
            out[y] = buf[pos:pos + 4 * w].reshape(w, 4)
            pos += 4 * w
    e = out[:, :, 3].astype(np.int32)
    f = np.where(e > 0, np.ldexp(1.0, e - 136), 0.0)
    return (out[:, :, :3] * f[:, :, None]).astype(np.float32)
