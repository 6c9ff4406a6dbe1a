"""Measured-run format: column names, metadata, the error type and the ``Run`` container.

A *run* is one braking manoeuvre stored as a time-series file (CSV or Parquet, chosen by the
file extension) plus a YAML sidecar ``<stem>.yaml`` holding a :class:`RunMetadata`.  The
column names are those of the simulation DataFrame (SI units encoded in the suffix).  See
``docs/run-format.md`` for the full specification.
"""

from __future__ import annotations

import math
import numbers
import re
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

import pandas as pd

from scooter_drake.schema import (
    AXES,
    BODY_SIGNALS,
    BRAKING_LEVEL_NAMES,
    COMMAND_SIGNALS,
    DECK_SIGNALS,
    GYRO_SIGNALS,
    SEGMENTS,
    SIGNALS,
    SPEED_SIGNALS,
    TIME,
    VEHICLE_SIGNALS,
    WHEEL_SIGNALS,
)

__all__ = [
    "AXES",
    "BODY_SIGNALS",
    "BRAKING_LEVEL_NAMES",
    "COMMAND_SIGNALS",
    "CUSTOM_PREFIX",
    "DATA_EXTENSIONS",
    "DECK_SIGNALS",
    "FORMAT_VERSION",
    "GYRO_SIGNALS",
    "MIN_SAMPLES",
    "PHYSICAL_LIMITS",
    "SEGMENTS",
    "SIGNALS",
    "SPEED_SIGNALS",
    "TIME",
    "VEHICLE_SIGNALS",
    "WHEEL_SIGNALS",
    "Run",
    "RunFormatError",
    "RunMetadata",
    "level_sort_key",
    "metadata_from_dict",
    "metadata_to_dict",
    "sidecar_path",
    "suggest_column",
]

FORMAT_VERSION = 1
"""Version written to (and accepted in) the ``format_version`` key of a sidecar."""

CUSTOM_PREFIX = "x_"
"""Prefix of user-defined extra columns (numeric, no physical range check)."""
_CUSTOM_RE = re.compile(r"x_[A-Za-z0-9_]+")

DATA_EXTENSIONS = (".csv", ".parquet", ".pq")
MIN_SAMPLES = 50
"""Fewest samples accepted in a run (0.25 s at 200 Hz; the 4th-order zero-phase filter needs
at least 27)."""


def _limits() -> dict[str, tuple[float, float]]:
    lim: dict[str, tuple[float, float]] = {}
    for name in WHEEL_SIGNALS:
        lim[name] = (-300.0, 300.0)  # rad/s; 300 rad/s at r = 0.1 m is 108 km/h
    lim["ax_deck_mps2"] = (-30.0, 30.0)  # m/s^2; ~3 g, far beyond tyre friction limits
    for name in GYRO_SIGNALS:
        lim[name] = (-35.0, 35.0)  # rad/s; 2000 deg/s = 34.9 rad/s, the IMU full scale
    for name in COMMAND_SIGNALS:
        lim[name] = (0.0, 1.0)  # dimensionless command
    lim["speed_mps"] = (-30.0, 30.0)  # m/s
    return lim


PHYSICAL_LIMITS: dict[str, tuple[float, float]] = _limits()
"""Closed interval of physically possible values per signal column (SI units)."""

# Base names (without unit suffix) -> SI column, used to suggest the right name.
_BASES: dict[str, str] = {}
for _name in SIGNALS:
    if _name.endswith(("_radps", "_mps2", "_mps")):
        _BASES[_name.rsplit("_", 1)[0]] = _name
    else:
        _BASES[_name] = _name
_BASES.update({"time": TIME, "t": TIME, "timestamp": TIME})


def suggest_column(name: str) -> str | None:
    """Return the SI column a unit-less or wrong-unit column name most likely means.

    Parameters
    ----------
    name : str
        An unknown column name, e.g. ``"ax_deck_g"`` or ``"omega_front_rpm"``.

    Returns
    -------
    str or None
        The expected SI column name (``"ax_deck_mps2"``, ``"omega_front_radps"``) or ``None``
        when nothing plausible matches.
    """
    low = name.strip().lower()
    candidates = [low]
    if "_" in low:
        candidates.append(low.rsplit("_", 1)[0])
    for cand in candidates:
        if cand in _BASES:
            return _BASES[cand]
    import difflib

    close = difflib.get_close_matches(low, (*SIGNALS, TIME), n=1, cutoff=0.75)
    return close[0] if close else None


class RunFormatError(ValueError):
    """A run file, sidecar or data set does not follow the run format.

    Attributes
    ----------
    file : str or None
        Offending file (or folder).
    field : str
        Column or metadata key at fault (``"file"``, ``"sidecar"``, ``"columns"`` for
        structural problems).
    value : Any
        Offending value.
    row : int or None
        0-based data row (the header is not counted; the CSV line number is ``row + 2``).
    time : float or None
        ``time_s`` of that row [s], when known.
    message : str
        Human explanation, including the expected value where there is one.
    """

    def __init__(
        self,
        file: str | Path | None,
        field: str,
        value: Any,
        message: str,
        row: int | None = None,
        time: float | None = None,
    ) -> None:
        self.file = None if file is None else str(file)
        self.field = field
        self.value = value
        self.message = message
        self.row = row
        self.time = time
        super().__init__(self._compose())

    def _compose(self) -> str:
        val = repr(self.value)
        if len(val) > 80:
            val = val[:77] + "..."
        where = ""
        if self.row is not None:
            where = f" at row {self.row}"
            if self.time is not None and math.isfinite(self.time):
                where += f" (time_s = {self.time:.6g} s)"
        elif self.time is not None:
            where = f" at time_s = {self.time:.6g} s"
        return f"{self.file}: field '{self.field}' value {val}{where}: {self.message}"

    def __reduce__(self):  # keep the exception picklable (pytest-xdist, multiprocessing)
        return (
            self.__class__,
            (self.file, self.field, self.value, self.message, self.row, self.time),
        )


def _is_real(x: Any) -> bool:
    return isinstance(x, numbers.Real) and not isinstance(x, bool)


def _real(file: Any, key: str, x: Any, lo: float, hi: float, what: str) -> float:
    if not _is_real(x) or not math.isfinite(float(x)) or not lo <= float(x) <= hi:
        raise RunFormatError(file, key, x, f"expected {what}")
    return float(x)


def _check_level(file: Any, x: Any) -> str | float:
    if isinstance(x, str):
        if x not in BRAKING_LEVEL_NAMES:
            raise RunFormatError(
                file, "braking_level", x, f"expected one of {BRAKING_LEVEL_NAMES} or S_b in [0, 1]"
            )
        return x
    return _real(file, "braking_level", x, 0.0, 1.0, "a level name or a number S_b in [0, 1]")


def _check_mapping(file: Any, key: str, x: Any, str_values: bool) -> dict:
    if x is None:
        return {}
    if not isinstance(x, dict):
        raise RunFormatError(file, key, x, "expected a mapping")
    for k, v in x.items():
        if not isinstance(k, str):
            raise RunFormatError(file, f"{key}.{k}", k, "keys must be strings")
        if str_values and not isinstance(v, str):
            raise RunFormatError(file, f"{key}.{k}", v, "expected a string description")
    return dict(x)


def _validated(values: dict[str, Any], file: Any) -> dict[str, Any]:
    """Check and normalise metadata field values; raise :class:`RunFormatError`."""
    out = dict(values)
    run_id = values["run_id"]
    if not isinstance(run_id, str) or not run_id.strip():
        raise RunFormatError(file, "run_id", run_id, "expected a non-empty string (quote it)")
    out["braking_level"] = _check_level(file, values["braking_level"])
    rep = values["repetition"]
    if not isinstance(rep, numbers.Integral) or isinstance(rep, bool) or rep < 1:
        raise RunFormatError(file, "repetition", rep, "expected an integer >= 1")
    out["repetition"] = int(rep)
    out["sampling_rate_hz"] = _real(
        file, "sampling_rate_hz", values["sampling_rate_hz"], 1e-9, 1e5, "a rate in (0, 1e5] Hz"
    )
    out["rider_mass_kg"] = _real(
        file, "rider_mass_kg", values["rider_mass_kg"], 1e-9, 300.0, "a mass in (0, 300] kg"
    )
    out["trigger_offset_s"] = _real(
        file, "trigger_offset_s", values["trigger_offset_s"], -10.0, 10.0, "a time in [-10, 10] s"
    )
    tb = values.get("t_brake_s")
    if tb is not None:
        out["t_brake_s"] = _real(file, "t_brake_s", tb, -math.inf, math.inf, "a finite time [s]")
    out["filtered"] = _check_mapping(file, "filtered", values.get("filtered"), True)
    for key in out["filtered"]:
        if key not in SIGNALS and not _CUSTOM_RE.fullmatch(key):
            raise RunFormatError(file, "filtered", key, "keys must be signal column names")
    notes = values.get("notes")
    if notes is None:
        notes = ""
    if not isinstance(notes, str):
        raise RunFormatError(file, "notes", notes, "expected a string")
    out["notes"] = notes
    out["extra"] = _check_mapping(file, "extra", values.get("extra"), False)
    return out


@dataclass
class RunMetadata:
    """Metadata of one measured (or virtual) run, stored in the YAML sidecar.

    Parameters
    ----------
    run_id : str
        Unique identifier of the run within its data set.
    braking_level : str or float
        Named level (``"light"``, ``"medium"``, ``"heavy"``) or brake severity S_b in [0, 1]
        [dimensionless].
    repetition : int
        Repetition number of this level, >= 1.
    sampling_rate_hz : float
        Nominal sampling rate of the time base [Hz].
    rider_mass_kg : float
        Rider mass [kg], in (0, 300].
    trigger_offset_s : float
        Clock offset of the body acquisition system (IMUs) relative to the vehicle system [s]:
        an event at vehicle time ``t_v`` is stamped ``t_body = t_v + trigger_offset_s`` by the
        body system, and the ``gyro_*`` columns are stored on their own stamps.  A positive
        offset means the body channels appear *late* in the file; ``align_body_to_vehicle``
        undoes it.  Use 0.0 when both systems share a clock.
    t_brake_s : float, optional
        True or annotated braking onset on the vehicle time base [s].
    filtered : dict of str to str
        Signals already filtered, with a description, e.g.
        ``{"ax_deck_mps2": "butterworth 4th order zero-phase 20 Hz"}``.
    notes : str
        Free text.
    extra : dict
        Free YAML-serialisable key/value pairs (weather, tyre pressure, ...).

    Raises
    ------
    RunFormatError
        When a field has a wrong type or is out of range (``file`` is ``"<RunMetadata>"``).
    """

    run_id: str
    braking_level: str | float
    repetition: int
    sampling_rate_hz: float
    rider_mass_kg: float
    trigger_offset_s: float
    t_brake_s: float | None = None
    filtered: dict[str, str] = field(default_factory=dict)
    notes: str = ""
    extra: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        values = {f.name: getattr(self, f.name) for f in fields(self)}
        for key, val in _validated(values, "<RunMetadata>").items():
            object.__setattr__(self, key, val)


REQUIRED_KEYS = (
    "run_id",
    "braking_level",
    "repetition",
    "sampling_rate_hz",
    "rider_mass_kg",
    "trigger_offset_s",
)
OPTIONAL_KEYS = ("t_brake_s", "filtered", "notes", "extra", "format_version")


def metadata_from_dict(d: Any, file: str | Path | None = None) -> RunMetadata:
    """Build a :class:`RunMetadata` from a parsed sidecar mapping.

    Parameters
    ----------
    d : Any
        Result of ``yaml.safe_load`` of the sidecar.
    file : str or Path, optional
        Sidecar path, for error messages.

    Returns
    -------
    RunMetadata

    Raises
    ------
    RunFormatError
        Not a mapping, missing or unknown keys, wrong types or out-of-range values.
    """
    if not isinstance(d, dict):
        raise RunFormatError(file, "sidecar", type(d).__name__, "expected a YAML mapping")
    for key in d:
        if key not in REQUIRED_KEYS and key not in OPTIONAL_KEYS:
            import difflib

            close = difflib.get_close_matches(str(key), REQUIRED_KEYS + OPTIONAL_KEYS, n=1)
            hint = f"; did you mean '{close[0]}'?" if close else "; put free keys under 'extra'"
            raise RunFormatError(file, str(key), d[key], "unknown metadata key" + hint)
    for key in REQUIRED_KEYS:
        if key not in d:
            raise RunFormatError(file, key, None, "missing required metadata key")
    version = d.get("format_version", FORMAT_VERSION)
    if version != FORMAT_VERSION or isinstance(version, bool):
        raise RunFormatError(file, "format_version", version, f"expected {FORMAT_VERSION}")
    values = {k: d.get(k) for k in REQUIRED_KEYS + OPTIONAL_KEYS if k != "format_version"}
    values = _validated(values, file)
    try:
        return RunMetadata(**values)
    except RunFormatError as exc:  # pragma: no cover - _validated already checked
        raise RunFormatError(file, exc.field, exc.value, exc.message) from None


def metadata_to_dict(meta: RunMetadata) -> dict[str, Any]:
    """Return the sidecar mapping of ``meta`` (with ``format_version``; ``None`` keys dropped).

    Parameters
    ----------
    meta : RunMetadata

    Returns
    -------
    dict
        Plain Python types, ready for ``yaml.safe_dump``.
    """
    d: dict[str, Any] = {"format_version": FORMAT_VERSION}
    for f in fields(meta):
        val = getattr(meta, f.name)
        if val is None:
            continue
        d[f.name] = dict(val) if isinstance(val, dict) else val
    return d


def level_sort_key(level: str | float) -> tuple[int, float]:
    """Sort key putting named levels first (light < medium < heavy), then S_b ascending.

    Parameters
    ----------
    level : str or float
        A braking level as in :attr:`RunMetadata.braking_level`.

    Returns
    -------
    tuple of (int, float)
    """
    if isinstance(level, str):
        return (0, float(BRAKING_LEVEL_NAMES.index(level)))
    return (1, float(level))


def sidecar_path(path: str | Path) -> Path:
    """Return the YAML sidecar path ``<stem>.yaml`` of a run data file.

    Parameters
    ----------
    path : str or Path
        Data file (``.csv``, ``.parquet`` or ``.pq``).

    Returns
    -------
    Path
    """
    p = Path(path)
    return p.with_suffix(".yaml")


def is_custom_column(name: str) -> bool:
    """Tell whether ``name`` is a user-defined extra column (``x_<name>``).

    Parameters
    ----------
    name : str

    Returns
    -------
    bool
    """
    return bool(_CUSTOM_RE.fullmatch(name))


@dataclass
class Run:
    """One run: its data, metadata, origin and the known signals it lacks.

    Parameters
    ----------
    data : pandas.DataFrame
        ``time_s`` [s] plus signal columns in SI units, float64, RangeIndex.
    meta : RunMetadata
        Sidecar metadata.
    path : Path, optional
        Data file the run was read from.
    absent_signals : tuple of str, optional
        Known signal columns (:data:`SIGNALS`) missing from ``data``; computed when omitted.
    """

    data: pd.DataFrame
    meta: RunMetadata
    path: Path | None = None
    absent_signals: tuple[str, ...] | None = None

    def __post_init__(self) -> None:
        if self.absent_signals is None:
            cols = set(self.data.columns)
            self.absent_signals = tuple(s for s in SIGNALS if s not in cols)
        else:
            self.absent_signals = tuple(self.absent_signals)

    @property
    def present_signals(self) -> tuple[str, ...]:
        """Known signal columns present in :attr:`data`, in canonical order."""
        cols = set(self.data.columns)
        return tuple(s for s in SIGNALS if s in cols)

    def has(self, signal: str) -> bool:
        """Tell whether the known signal column ``signal`` is present."""
        return signal in self.data.columns
