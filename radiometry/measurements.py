"""Reflectance measurement tables: what a gonioreflectometer records.

One row is one measurement: a pair of directions in the sample's local
frame (z = normal, x = tangent) and a reading. The CSV form is

* directions, either as angles in degrees ``theta_o, phi_o, theta_i, phi_i``
  (θ in [0, 90], φ any finite number) or as vectors
  ``wo_x, wo_y, wo_z, wi_x, wi_y, wi_z`` (any non-zero length, normalized on
  reading; z >= 0), not both;
* exactly one kind of reading:

  ========================  ================================================
  ``f_r``                   the BRDF itself, 1/sr
  ``radiance`` and          reflected radiance L in W/(m² sr) and the
  ``irradiance``            irradiance E > 0 on the sample in W/m² (cos θi
                            included), so that L = f_r E
  ``counts`` and            photon counts (non-negative integers), Poisson
  ``expected_per_unit``     with mean f_r k, k > 0 the expected counts per
                            unit f_r (sr), i.e. E × étendue × exposure /
                            photon energy (:mod:`radiometry.gonio`)
  ========================  ================================================

* optionally ``sigma``, the standard deviation of the reading in its own
  unit (1/sr or W/(m² sr)), > 0; not allowed with counts, whose noise is
  Poisson.

``f_r`` and ``radiance`` may be negative: they are noisy readings (after
dark subtraction a Gaussian reading of a small signal can be), and
clipping them would bias a fit. Only grey (single-channel) readings are
supported: fit one colour channel at a time.

Cells are plain decimal numbers (ASCII digits, optional sign, point and
exponent). Lines starting with ``#`` are comments; ``# key: value`` lines
before the header become the table's ``meta`` (provenance, e.g. the
simulated model and seed; each key once) and are written back. Every problem raises :class:`MeasurementError` (a
``ValueError``) naming the row, the line and the column.

References
----------
Nicodemus, Richmond, Hsia, Ginsberg, Limperis (1977), *Geometrical
Considerations and Nomenclature for Reflectance*, NBS Monograph 160 (the
BRDF as dL/dE).
"""

from __future__ import annotations

import csv
import math
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .frames import spherical_angles, spherical_direction
from .io import write_text

__all__ = [
    "ANGLE_COLUMNS",
    "VECTOR_COLUMNS",
    "KINDS",
    "MeasurementError",
    "MeasurementTable",
    "parse_csv",
    "read_csv",
]

ANGLE_COLUMNS = ("theta_o", "phi_o", "theta_i", "phi_i")
VECTOR_COLUMNS = ("wo_x", "wo_y", "wo_z", "wi_x", "wi_y", "wi_z")
#: Reading kind -> (value column, companion column or None).
KINDS = {"f_r": None, "radiance": "irradiance", "counts": "expected_per_unit"}
_COMPANIONS = tuple(c for c in KINDS.values() if c)
_ALLOWED = ANGLE_COLUMNS + VECTOR_COLUMNS + tuple(KINDS) + _COMPANIONS + ("sigma",)
_RGB_SUFFIXES = ("_r", "_g", "_b")
_UNIT_SLACK = 4.0 * np.finfo(np.float64).eps
# A plain decimal number. float() also takes "1_000", fullwidth and other
# scripts' digits ("１２" is 12.0): a cell in those forms is more likely a
# mistake than a measurement, so it is refused rather than reinterpreted.
_DECIMAL = re.compile(r"[+-]?(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][+-]?[0-9]+)?", re.ASCII)


class MeasurementError(ValueError):
    """A malformed measurement table.

    Attributes
    ----------
    row : int or None
        0-based data row of the problem, None for whole-table problems.
    column : str or None
        Column of the problem, if one.
    """

    def __init__(self, message: str, row: int | None = None, column: str | None = None):
        super().__init__(message)
        self.row = row
        self.column = column


@dataclass(frozen=True, eq=False)
class MeasurementTable:
    """Validated reflectance measurements, grey, one row per direction pair.

    Build it with :meth:`from_angles` or :meth:`from_vectors` (or
    :func:`read_csv`); the constructor validates every field.

    Attributes
    ----------
    wo, wi : (N, 3) float
        Unit outgoing (toward the detector) and incident (toward the light)
        directions in the sample's local frame, z >= 0.
    kind : {"f_r", "radiance", "counts"}
        What ``value`` holds.
    value : (N,) float
        The readings: f_r in 1/sr, radiance in W/(m² sr), or counts.
    sigma : (N,) float or None
        Standard deviation of each reading, its unit; None when unknown.
    irradiance : (N,) float or None
        Irradiance on the sample in W/m² (``kind == "radiance"`` only).
    expected_per_unit : (N,) float or None
        Expected counts per unit f_r, sr (``kind == "counts"`` only).
    angles : (N, 4) float or None
        ``theta_o, phi_o, theta_i, phi_i`` in degrees when the directions
        were given as angles (kept so that a CSV round trip is exact).
    meta : dict of str to str
        Provenance written as ``# key: value`` comment lines.
    """

    wo: np.ndarray
    wi: np.ndarray
    kind: str
    value: np.ndarray
    sigma: np.ndarray | None = None
    irradiance: np.ndarray | None = None
    expected_per_unit: np.ndarray | None = None
    angles: np.ndarray | None = None
    meta: dict = field(default_factory=dict)

    def __post_init__(self):
        if self.kind not in KINDS:
            raise MeasurementError(f"kind must be one of {', '.join(KINDS)}, got {self.kind!r}")
        wo = _directions("wo", self.wo)
        n = len(wo)
        if n == 0:
            raise MeasurementError("the table has no data rows")
        wi = _directions("wi", self.wi, n)
        value = _column(self.kind, self.value, n)
        companion = KINDS[self.kind]
        extras = {"sigma": self.sigma, "irradiance": self.irradiance, "expected_per_unit": self.expected_per_unit}
        for name, arr in extras.items():
            if arr is None and name == companion:
                raise MeasurementError(f"a {self.kind!r} table needs the column {companion!r}", column=companion)
            if arr is not None and name in _COMPANIONS and name != companion:
                raise MeasurementError(f"column {name!r} belongs with {_kind_of(name)!r} readings, not {self.kind!r}", column=name)
        if self.kind == "counts" and self.sigma is not None:
            raise MeasurementError("counts are Poisson: drop the 'sigma' column", column="sigma")
        for name, arr in extras.items():
            if arr is not None:
                arr = _column(name, arr, n)
                _check_positive(name, arr)
                _freeze(self, name, arr)
        if self.kind == "counts":
            _check_counts(value)
        if companion:
            # f_r = reading / scale must be a finite number too (1e300 / 1e-300 is not).
            scale = getattr(self, companion)
            with np.errstate(over="ignore"):
                bad = ~np.isfinite(value / scale)
            if bad.any():
                r = int(np.argmax(bad))
                raise MeasurementError(
                    f"column {self.kind!r} / column {companion!r} = {value[r]:g} / {scale[r]:g} overflows: "
                    "f_r must be finite", row=r, column=companion)
        angles = self.angles
        if angles is not None:
            angles = _angles(angles, n)
            _freeze(self, "angles", angles)
        _freeze(self, "wo", wo)
        _freeze(self, "wi", wi)
        _freeze(self, "value", value)
        meta = {str(k): _one_line(v) for k, v in dict(self.meta).items()}
        object.__setattr__(self, "meta", meta)

    def __repr__(self) -> str:
        extras = [k for k in ("sigma", "irradiance", "expected_per_unit") if getattr(self, k) is not None]
        return f"MeasurementTable(kind={self.kind!r}, rows={len(self)}, columns={extras})"

    # -- construction -------------------------------------------------------
    @classmethod
    def from_angles(cls, theta_o, phi_o, theta_i, phi_i, **readings) -> "MeasurementTable":
        """A table from angles in degrees (θ in [0, 90], φ finite).

        Parameters
        ----------
        theta_o, phi_o, theta_i, phi_i : (N,) float
            Polar and azimuthal angles of wo and wi, degrees.
        **readings
            Exactly one of ``f_r``, ``radiance``, ``counts`` (N,), with its
            companion column and optionally ``sigma`` and ``meta``.
        """
        first = _column(ANGLE_COLUMNS[0], theta_o)
        n = len(first)
        rest = [_column(name, a, n) for name, a in zip(ANGLE_COLUMNS[1:], (phi_o, theta_i, phi_i))]
        angles = _angles(np.stack([first, *rest], axis=1), n)
        rad = np.deg2rad(angles)
        wo = spherical_direction(rad[:, 0], rad[:, 1])
        wi = spherical_direction(rad[:, 2], rad[:, 3])
        return cls._with_readings(wo, wi, angles, readings)

    @classmethod
    def from_vectors(cls, wo, wi, **readings) -> "MeasurementTable":
        """A table from direction vectors ``(N, 3)`` (normalized here, z >= 0).

        ``readings`` as in :meth:`from_angles`.
        """
        return cls._with_readings(wo, wi, None, readings)

    @classmethod
    def _with_readings(cls, wo, wi, angles, readings):
        kinds = [k for k in KINDS if k in readings]
        if len(kinds) != 1:
            raise MeasurementError(f"give exactly one reading of {', '.join(KINDS)}, got {kinds or 'none'}")
        unknown = set(readings) - set(KINDS) - set(_COMPANIONS) - {"sigma", "meta"}
        if unknown:
            raise MeasurementError(f"unknown reading {sorted(unknown)[0]!r}")
        kind = kinds[0]
        return cls(wo=wo, wi=wi, kind=kind, value=readings[kind], angles=angles,
                   **{k: v for k, v in readings.items() if k != kind})

    # -- derived quantities -------------------------------------------------
    def __len__(self) -> int:
        return len(self.value)

    def scale(self) -> np.ndarray:
        """``(N,)`` factor s with reading = s · f_r: 1, E (W/m²) or k (sr)."""
        if self.kind == "radiance":
            return self.irradiance
        if self.kind == "counts":
            return self.expected_per_unit
        return np.ones(len(self))

    def f_r(self) -> np.ndarray:
        """``(N,)`` the readings as BRDF values in 1/sr (reading / :meth:`scale`)."""
        return self.value / self.scale()

    def angles_deg(self) -> np.ndarray:
        """``(N, 4)`` ``theta_o, phi_o, theta_i, phi_i`` in degrees, φ in [0, 360)."""
        if self.angles is not None:
            a = self.angles.copy()
            a[:, [1, 3]] = np.mod(a[:, [1, 3]], 360.0)
            return a
        to, po = spherical_angles(self.wo)
        ti, pi = spherical_angles(self.wi)
        return np.rad2deg(np.stack([to, po, ti, pi], axis=1))

    # -- CSV ------------------------------------------------------------------
    def to_csv_text(self) -> str:
        """The table as CSV text, floats in round-trip (shortest repr) form."""
        if self.angles is not None:
            names, cols = list(ANGLE_COLUMNS), [self.angles[:, k] for k in range(4)]
        else:
            names = list(VECTOR_COLUMNS)
            cols = [self.wo[:, k] for k in range(3)] + [self.wi[:, k] for k in range(3)]
        names.append(self.kind)
        cols.append(self.value)
        for name in (KINDS[self.kind], "sigma"):
            if name and getattr(self, name) is not None:
                names.append(name)
                cols.append(getattr(self, name))
        lines = [f"# {k}: {v}" for k, v in self.meta.items()]
        lines.append(",".join(names))
        fmt = [_format_count if n == "counts" else repr for n in names]
        for row in zip(*(c.tolist() for c in cols)):
            lines.append(",".join(f(x) for f, x in zip(fmt, row)))
        return "\n".join(lines) + "\n"

    def write_csv(self, path) -> None:
        """Write :meth:`to_csv_text` to ``path`` atomically."""
        write_text(path, self.to_csv_text())


def read_csv(path) -> MeasurementTable:
    """Read and validate a measurement CSV file (UTF-8, optional BOM).

    Raises
    ------
    MeasurementError
        For any malformed content, naming the file, row, line and column.
    OSError
        If the file cannot be read.
    """
    path = Path(path)
    data = path.read_bytes()
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise MeasurementError(f"{path}: not UTF-8 text ({exc.reason} at byte {exc.start})") from None
    return parse_csv(text, source=str(path))


def parse_csv(text: str, *, source: str = "<text>") -> MeasurementTable:
    """Parse and validate measurement CSV text (see the module docstring).

    Parameters
    ----------
    text : str
        The CSV content.
    source : str
        Name used in error messages (the file name).

    Raises
    ------
    MeasurementError
        For an empty table, missing, unknown, RGB or duplicate columns,
        ragged rows, non-numeric, non-finite or out-of-range cells; the
        message names the row (1-based), its line and the column.
    """
    meta, header, header_line, rows = _split(text, source)
    columns = _check_header(header, header_line, source)
    if not rows:
        raise MeasurementError(f"{source}: no data rows after the header (line {header_line})")
    lines = [line for line, _ in rows]
    values = {name: np.empty(len(rows)) for name in columns}
    for r, (line, cells) in enumerate(rows):
        if len(cells) != len(columns):
            raise MeasurementError(
                f"{source}: row {r + 1} (line {line}) has {len(cells)} cells, the header has {len(columns)}", row=r
            )
        for name, cell in zip(columns, cells):
            values[name][r] = _number(cell, source, r, line, name)
    directions = ("angles", ANGLE_COLUMNS) if "theta_o" in values else ("vectors", VECTOR_COLUMNS)
    readings = {k: values[k] for k in values if k not in ANGLE_COLUMNS + VECTOR_COLUMNS}
    try:
        if directions[0] == "angles":
            return MeasurementTable.from_angles(*(values[c] for c in ANGLE_COLUMNS), meta=meta, **readings)
        wo = np.stack([values[c] for c in VECTOR_COLUMNS[:3]], axis=1)
        wi = np.stack([values[c] for c in VECTOR_COLUMNS[3:]], axis=1)
        return MeasurementTable.from_vectors(wo, wi, meta=meta, **readings)
    except MeasurementError as exc:
        where = f"row {exc.row + 1} (line {lines[exc.row]}): " if exc.row is not None else ""
        raise MeasurementError(f"{source}: {where}{exc}", row=exc.row, column=exc.column) from None


# -- parsing helpers ------------------------------------------------------------

def _split(text, source):
    """Comments -> meta; the header; the data rows as (line number, cells)."""
    if not isinstance(text, str):
        raise MeasurementError(f"{source}: CSV text must be a str, got {type(text).__name__}")
    text = text.removeprefix("\ufeff")  # a byte-order mark left by a plain utf-8 decode
    meta, header, header_line, rows = {}, None, 0, []
    # Lines end at \n, \r\n or \r only, as for the csv module: str.splitlines() would
    # also break at \x1c-\x1e, \x85 and \u2028 inside a comment or a cell.
    for number, line in enumerate(re.split(r"\r\n|\r|\n", text), start=1):
        stripped = line.strip()
        if not stripped:
            continue
        if stripped.startswith("#"):
            key, sep, value = stripped[1:].partition(":")
            if sep and header is None and key.strip():
                if key.strip() in meta:
                    raise MeasurementError(f"{source}: line {number}: metadata key {key.strip()!r} given twice "
                                           "(each '# key: value' line before the header names a different key)")
                meta[key.strip()] = value.strip()
            continue
        try:
            cells = next(csv.reader([line], strict=True))
        except csv.Error as exc:
            raise MeasurementError(f"{source}: line {number} is not valid CSV ({exc})") from None
        if header is None:
            header, header_line = cells, number
        else:
            rows.append((number, cells))
    if header is None:
        raise MeasurementError(f"{source}: empty file (no header line)")
    return meta, header, header_line, rows


def _check_header(header, line, source):
    names = [h.strip() for h in header]
    where = f"{source}: header (line {line})"
    seen = {}
    for k, name in enumerate(names):
        if not name:
            raise MeasurementError(f"{where}: column {k + 1} has no name")
        if name in seen:
            raise MeasurementError(f"{where}: duplicate column {name!r} (columns {seen[name] + 1} and {k + 1})", column=name)
        seen[name] = k
    for name in names:
        if name in _ALLOWED:
            continue
        base = name[:-2]
        if name.endswith(_RGB_SUFFIXES) and base in ("f_r", "radiance", "irradiance", "counts", "sigma"):
            raise MeasurementError(
                f"{where}: RGB column {name!r} is not supported; tables are grey, fit one channel at a time "
                f"(name its column {base!r})", column=name)
        raise MeasurementError(f"{where}: unknown column {name!r}; allowed: {', '.join(_ALLOWED)}", column=name)
    has_angles = [c for c in ANGLE_COLUMNS if c in seen]
    has_vectors = [c for c in VECTOR_COLUMNS if c in seen]
    if has_angles and has_vectors:
        raise MeasurementError(f"{where}: give directions as angles or as vectors, not both")
    group = ANGLE_COLUMNS if has_angles or not has_vectors else VECTOR_COLUMNS
    missing = [c for c in group if c not in seen]
    if missing:
        raise MeasurementError(f"{where}: missing column(s) {', '.join(missing)}", column=missing[0])
    kinds = [k for k in KINDS if k in seen]
    if len(kinds) != 1:
        got = f"got {', '.join(kinds)}" if kinds else "got none"
        raise MeasurementError(f"{where}: need exactly one reading column of {', '.join(KINDS)}, {got}")
    companion = KINDS[kinds[0]]
    if companion and companion not in seen:
        raise MeasurementError(f"{where}: missing column {companion!r}, which {kinds[0]!r} readings need", column=companion)
    for other in _COMPANIONS:  # checked here too, so that the message gives the header's line
        if other in seen and other != companion:
            raise MeasurementError(f"{where}: column {other!r} belongs with {_kind_of(other)!r} readings, "
                                   f"not {kinds[0]!r}", column=other)
    if kinds[0] == "counts" and "sigma" in seen:
        raise MeasurementError(f"{where}: counts are Poisson: drop the 'sigma' column", column="sigma")
    return names


def _number(cell, source, r, line, name):
    try:
        x = float(cell)
    except ValueError:
        raise MeasurementError(
            f"{source}: row {r + 1} (line {line}), column {name!r}: {cell.strip()!r} is not a number",
            row=r, column=name) from None
    if not math.isfinite(x):
        raise MeasurementError(f"{source}: row {r + 1} (line {line}), column {name!r}: must be finite, got {x}",
                               row=r, column=name)
    if not _DECIMAL.fullmatch(cell.strip()):
        raise MeasurementError(
            f"{source}: row {r + 1} (line {line}), column {name!r}: {cell.strip()!r} is not a plain decimal number "
            "(ASCII digits, an optional sign, point and exponent; no '_' or other scripts' digits)",
            row=r, column=name)
    return x


# -- validation helpers -----------------------------------------------------------

def _kind_of(companion):
    return next(k for k, c in KINDS.items() if c == companion)


def _column(name, value, n=None) -> np.ndarray:
    try:
        arr = np.array(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise MeasurementError(f"column {name!r} must be numeric", column=name) from None
    if arr.ndim != 1:
        raise MeasurementError(f"column {name!r} must have shape (N,), got shape {arr.shape}", column=name)
    if n is not None and len(arr) != n:
        raise MeasurementError(f"column {name!r} has {len(arr)} rows, expected {n}", column=name)
    bad = ~np.isfinite(arr)
    if bad.any():
        r = int(np.argmax(bad))
        raise MeasurementError(f"column {name!r} must be finite, got {arr[r]}", row=r, column=name)
    return arr


def _directions(name, value, n=None) -> np.ndarray:
    try:
        arr = np.array(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise MeasurementError(f"{name} must be numeric", column=name) from None
    if arr.ndim != 2 or arr.shape[1] != 3 or (n is not None and len(arr) != n):
        rows = "N" if n is None else n
        raise MeasurementError(f"{name} must have shape ({rows}, 3), got shape {arr.shape}", column=name)
    bad = ~np.isfinite(arr).all(axis=1)
    if bad.any():
        r = int(np.argmax(bad))
        raise MeasurementError(f"{name} must be finite, got {arr[r].tolist()}", row=r, column=name)
    # Each row divided by its largest component first: the squares of 1e200 or
    # 1e-200 would overflow to inf or underflow to 0 and lose the direction.
    big = np.max(np.abs(arr), axis=1)
    zero = ~(big > 0)
    if zero.any():
        raise MeasurementError(f"{name} must be a non-zero vector ({name}_x, {name}_y, {name}_z are all 0)",
                               row=int(np.argmax(zero)), column=f"{name}_x")
    scaled = arr / big[:, None]
    with np.errstate(over="ignore"):
        norm = np.sqrt(np.einsum("ij,ij->i", arr, arr))
    # Vectors already unit to rounding are kept as they are, so that writing
    # a table and reading it back gives the same bits.
    unit = np.where((np.abs(norm - 1.0) <= _UNIT_SLACK)[:, None], arr,
                    scaled / np.sqrt(np.einsum("ij,ij->i", scaled, scaled))[:, None])
    below = unit[:, 2] < 0
    if below.any():
        r = int(np.argmax(below))
        raise MeasurementError(f"{name} must point above the surface ({name}_z >= 0), got {arr[r].tolist()}",
                               row=r, column=f"{name}_z")
    return unit


def _angles(arr, n) -> np.ndarray:
    arr = np.array(arr, dtype=np.float64)
    if arr.shape != (n, 4):
        raise MeasurementError(f"angles must have shape ({n}, 4), got shape {arr.shape}")
    for k, name in enumerate(ANGLE_COLUMNS):
        col = arr[:, k]
        bad = ~np.isfinite(col)
        if k in (0, 2):
            bad |= (col < 0.0) | (col > 90.0)
        if bad.any():
            r = int(np.argmax(bad))
            allowed = "in [0, 90] degrees" if k in (0, 2) else "finite"
            raise MeasurementError(f"column {name!r} must be {allowed}, got {col[r]:g}", row=r, column=name)
    return arr


def _check_positive(name, arr):
    bad = ~(arr > 0)
    if bad.any():
        r = int(np.argmax(bad))
        raise MeasurementError(f"column {name!r} must be > 0, got {arr[r]:g}", row=r, column=name)


def _check_counts(arr):
    bad = (arr < 0) | (arr != np.floor(arr))
    if bad.any():
        r = int(np.argmax(bad))
        raise MeasurementError(f"column 'counts' must be a non-negative integer, got {arr[r]:g}", row=r, column="counts")


def _freeze(obj, name, arr):
    arr = np.array(arr, dtype=np.float64)
    arr.flags.writeable = False
    object.__setattr__(obj, name, arr)


def _format_count(x: float) -> str:
    return str(int(x))


def _one_line(value) -> str:
    return " ".join(str(value).split())
