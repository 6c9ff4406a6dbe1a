"""Tuning variables: bounded parameters addressed by dotted paths into a configuration object.

A :class:`Parameter` names one scalar of a (nested) configuration, e.g. a
:class:`scooter_drake.config.SimulationConfig`, by a dotted *path*: each segment is an attribute
name (dataclasses and plain objects), a dict key, or an integer index into a list, tuple or
one-dimensional array, e.g. ``"powertrain.rear_brake_torque_Nm"``,
``"rider.gains.right_ankle_flexion.p"`` or ``"model.lumped_rider_com_in_deck_m.0"``.

A :class:`ParameterSet` is the ordered vector ``x`` of the optimisation problem (Eq. 3 of the
paper): its bounds, the affine map to the unit box ``[0, 1]^n`` used by the solvers
(``u = (x - lower) / (upper - lower)``), and :meth:`ParameterSet.apply`, which returns a deep copy
of a configuration with the values of ``x`` written at the parameters' paths.
"""

from __future__ import annotations

import copy
import dataclasses
import math
from collections.abc import Iterable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import yaml

__all__ = ["Parameter", "ParameterSet", "get_path", "set_path"]


@dataclasses.dataclass(frozen=True)
class Parameter:
    """One bounded scalar tuning variable.

    Attributes
    ----------
    name : str
        Unique, non-empty identifier (column name in histories and tables).
    path : str
        Dotted path of the value in the configuration object (see the module docstring).
    lower, upper : float
        Finite bounds, ``lower < upper``, in ``unit``.
    initial : float or None
        Starting value within the bounds (used by local solvers); ``None`` means the midpoint.
    unit : str
        Unit of the value, for reports only.
    description : str
        Free text, for reports only.
    """

    name: str
    path: str
    lower: float
    upper: float
    initial: float | None = None
    unit: str = ""
    description: str = ""

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name.strip():
            raise ValueError(f"parameter name must be a non-empty string, got {self.name!r}")
        if not isinstance(self.path, str) or not self.path:
            raise ValueError(f"parameter {self.name!r}: path must be a non-empty string")
        segments = self.path.split(".")
        if any(not s for s in segments):
            raise ValueError(f"parameter {self.name!r}: path {self.path!r} has an empty segment")
        for field in ("lower", "upper"):
            value = getattr(self, field)
            if isinstance(value, bool) or not isinstance(value, int | float | np.floating):
                raise ValueError(
                    f"parameter {self.name!r}: {field} must be a number, got {value!r}"
                )
            if not math.isfinite(value):
                raise ValueError(f"parameter {self.name!r}: {field} = {value} is not finite")
            object.__setattr__(self, field, float(value))
        if not self.lower < self.upper:
            raise ValueError(
                f"parameter {self.name!r}: needs lower < upper, got [{self.lower}, {self.upper}]"
            )
        if self.initial is not None:
            init = self.initial
            if isinstance(init, bool) or not isinstance(init, int | float | np.floating):
                raise ValueError(f"parameter {self.name!r}: initial must be a number, got {init!r}")
            if not math.isfinite(init):
                raise ValueError(f"parameter {self.name!r}: initial = {init} is not finite")
            if not self.lower <= init <= self.upper:
                raise ValueError(
                    f"parameter {self.name!r}: initial = {init} outside the bounds "
                    f"[{self.lower}, {self.upper}]"
                )
            object.__setattr__(self, "initial", float(init))

    @property
    def start(self) -> float:
        """``initial`` or, when unset, the midpoint of the bounds."""
        return self.initial if self.initial is not None else 0.5 * (self.lower + self.upper)

    def to_dict(self) -> dict[str, Any]:
        """Plain mapping (YAML form); ``initial``, ``unit``, ``description`` only when set."""
        out: dict[str, Any] = {
            "name": self.name,
            "path": self.path,
            "lower": self.lower,
            "upper": self.upper,
        }
        if self.initial is not None:
            out["initial"] = self.initial
        if self.unit:
            out["unit"] = self.unit
        if self.description:
            out["description"] = self.description
        return out


# --------------------------------------------------------------------------------------------
# Dotted-path access
# --------------------------------------------------------------------------------------------


def _index(segment: str, size: int, path: str, where: str) -> int:
    try:
        i = int(segment)
    except ValueError:
        raise ValueError(
            f"path {path!r}: segment {segment!r} after {where!r} must be an integer index "
            f"(the object there is a sequence)"
        ) from None
    if not -size <= i < size:
        raise ValueError(
            f"path {path!r}: index {segment!r} after {where!r} is out of range (length {size})"
        )
    return i


def _dict_key(obj: Mapping, segment: str, path: str, where: str) -> Any:
    if segment in obj:
        return segment
    try:
        as_int = int(segment)
    except ValueError:
        as_int = None
    if as_int is not None and as_int in obj:
        return as_int
    keys = ", ".join(repr(k) for k in list(obj)[:20])
    raise ValueError(
        f"path {path!r}: segment {segment!r} does not exist: the dict at {where!r} has keys {keys}"
    )


def _child(obj: Any, segment: str, path: str, where: str) -> Any:
    if isinstance(obj, Mapping):
        return obj[_dict_key(obj, segment, path, where)]
    if isinstance(obj, list | tuple):
        return obj[_index(segment, len(obj), path, where)]
    if isinstance(obj, np.ndarray):
        if obj.ndim != 1:
            raise ValueError(f"path {path!r}: array at {where!r} must be one-dimensional")
        return obj[_index(segment, obj.shape[0], path, where)]
    if isinstance(obj, str | bytes | int | float | bool) or obj is None:
        raise ValueError(
            f"path {path!r}: segment {segment!r} does not exist: {where!r} is a "
            f"{type(obj).__name__}, which has no fields"
        )
    if segment.startswith("_") or not hasattr(obj, segment):
        if dataclasses.is_dataclass(obj):
            names = ", ".join(f.name for f in dataclasses.fields(obj))
            hint = f" (fields: {names})"
        else:
            hint = ""
        raise ValueError(
            f"path {path!r}: segment {segment!r} does not exist in {type(obj).__name__} "
            f"at {where!r}{hint}"
        )
    return getattr(obj, segment)


def get_path(obj: Any, path: str) -> Any:
    """Value at a dotted ``path`` in ``obj``.

    Raises ``ValueError`` naming the segment that does not exist.
    """
    where = "<root>"
    for segment in path.split("."):
        obj = _child(obj, segment, path, where)
        where = segment if where == "<root>" else f"{where}.{segment}"
    return obj


def _is_number(value: Any) -> bool:
    return isinstance(value, int | float | np.integer | np.floating) and not isinstance(
        value, bool | np.bool_
    )


def _set_in(obj: Any, segments: Sequence[str], value: float, path: str, where: str) -> Any:
    """Write ``value`` at ``segments`` below ``obj`` (already a private copy); return ``obj``.

    Returns a new object where ``obj`` cannot be modified in place (tuples, frozen dataclasses).
    Dataclasses on the path get their ``__post_init__`` checks re-run after the write.
    """
    segment, rest = segments[0], segments[1:]
    child = _child(obj, segment, path, where)
    here = segment if where == "<root>" else f"{where}.{segment}"
    if rest:
        new_child = _set_in(child, rest, value, path, here)
    else:
        if not _is_number(child):
            raise ValueError(
                f"path {path!r} holds a {type(child).__name__} ({child!r:.60}), not a number"
            )
        new_child = value
    if isinstance(obj, Mapping):
        obj[_dict_key(obj, segment, path, where)] = new_child
        return obj
    if isinstance(obj, list | np.ndarray):
        obj[int(segment)] = new_child
        return obj
    if isinstance(obj, tuple):
        items = list(obj)
        items[int(segment)] = new_child
        return type(obj)(*items) if hasattr(obj, "_fields") else tuple(items)
    params = getattr(type(obj), "__dataclass_params__", None)
    if params is not None and params.frozen:
        return dataclasses.replace(obj, **{segment: new_child})
    setattr(obj, segment, new_child)
    post_init = getattr(obj, "__post_init__", None)
    if dataclasses.is_dataclass(obj) and post_init is not None:
        post_init()
    return obj


def set_path(obj: Any, path: str, value: float) -> Any:
    """Deep copy of ``obj`` with the number at ``path`` replaced by ``float(value)``.

    The input is never modified. Raises ``ValueError`` if a segment does not exist, the leaf is
    not a number, or a dataclass check (``__post_init__``) on the path rejects the new value.
    """
    return _set_in(copy.deepcopy(obj), path.split("."), float(value), path, "<root>")


# --------------------------------------------------------------------------------------------
# Parameter set
# --------------------------------------------------------------------------------------------


class ParameterSet:
    """Ordered, immutable collection of :class:`Parameter` (the decision vector ``x``).

    Parameters
    ----------
    parameters : iterable of Parameter (or mappings with Parameter's fields)
        At least one; names and paths must be unique.
    """

    def __init__(self, parameters: Iterable[Parameter | Mapping[str, Any]]):
        items = tuple(p if isinstance(p, Parameter) else Parameter(**p) for p in parameters)
        if not items:
            raise ValueError("a ParameterSet needs at least one parameter")
        for attr in ("name", "path"):
            seen: set[str] = set()
            for p in items:
                key = getattr(p, attr)
                if key in seen:
                    raise ValueError(f"duplicate parameter {attr} {key!r}")
                seen.add(key)
        self._parameters = items
        self._lower = np.array([p.lower for p in items], dtype=float)
        self._upper = np.array([p.upper for p in items], dtype=float)
        self._lower.flags.writeable = False
        self._upper.flags.writeable = False

    # -- container protocol ------------------------------------------------------------------
    def __len__(self) -> int:
        return len(self._parameters)

    def __iter__(self) -> Iterator[Parameter]:
        return iter(self._parameters)

    def __getitem__(self, key: int | str) -> Parameter:
        if isinstance(key, str):
            for p in self._parameters:
                if p.name == key:
                    return p
            raise KeyError(key)
        return self._parameters[key]

    def __eq__(self, other: object) -> bool:
        return isinstance(other, ParameterSet) and self._parameters == other._parameters

    def __hash__(self) -> int:
        return hash(self._parameters)

    def __repr__(self) -> str:
        return f"ParameterSet({list(self._parameters)!r})"

    # -- vectors -------------------------------------------------------------------------------
    @property
    def parameters(self) -> tuple[Parameter, ...]:
        return self._parameters

    @property
    def names(self) -> list[str]:
        return [p.name for p in self._parameters]

    @property
    def paths(self) -> list[str]:
        return [p.path for p in self._parameters]

    @property
    def lower(self) -> np.ndarray:
        """Lower bounds, shape ``(n,)`` (read-only)."""
        return self._lower

    @property
    def upper(self) -> np.ndarray:
        """Upper bounds, shape ``(n,)`` (read-only)."""
        return self._upper

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """``(lower, upper)`` copies, each shape ``(n,)``."""
        return self._lower.copy(), self._upper.copy()

    @property
    def initial(self) -> np.ndarray:
        """Start point: each parameter's ``initial``, or the midpoint where unset."""
        return np.array([p.start for p in self._parameters], dtype=float)

    def _check_shape(self, x: Any, what: str) -> np.ndarray:
        arr = np.asarray(x, dtype=float)
        if arr.shape[-1:] != (len(self),) or arr.ndim > 2:
            raise ValueError(
                f"{what} must have shape ({len(self)},) or (m, {len(self)}), got {arr.shape}"
            )
        return arr

    def to_unit(self, x: Any) -> np.ndarray:
        """Map physical values to the unit box: ``(x - lower) / (upper - lower)``.

        Accepts shape ``(n,)`` or ``(m, n)``; no clipping.
        """
        arr = self._check_shape(x, "x")
        return (arr - self._lower) / (self._upper - self._lower)

    def from_unit(self, u: Any) -> np.ndarray:
        """Inverse of :meth:`to_unit`: ``lower + u (upper - lower)``; shape ``(n,)``/``(m, n)``."""
        arr = self._check_shape(u, "u")
        return self._lower + arr * (self._upper - self._lower)

    def clip(self, x: Any) -> np.ndarray:
        """``x`` clipped to the bounds."""
        return np.clip(self._check_shape(x, "x"), self._lower, self._upper)

    def contains(self, x: Any) -> bool:
        """Whether every entry of ``x`` (shape ``(n,)``) lies within its bounds."""
        arr = self._check_shape(x, "x")
        return bool(np.all((arr >= self._lower) & (arr <= self._upper)))

    def as_dict(self, x: Any) -> dict[str, float]:
        """``{name: value}`` of a vector of shape ``(n,)``."""
        arr = self._check_shape(x, "x")
        if arr.ndim != 1:
            raise ValueError(f"x must have shape ({len(self)},), got {arr.shape}")
        return {p.name: float(v) for p, v in zip(self._parameters, arr, strict=True)}

    # -- configurations ------------------------------------------------------------------------
    def values_in(self, config: Any) -> np.ndarray:
        """Current values of the parameters' paths in ``config``, shape ``(n,)``."""
        values = []
        for p in self._parameters:
            value = get_path(config, p.path)
            if not _is_number(value):
                raise ValueError(f"path {p.path!r} holds a {type(value).__name__}, not a number")
            values.append(float(value))
        return np.array(values, dtype=float)

    def apply(self, config: Any, x: Any) -> Any:
        """Deep copy of ``config`` with ``x[i]`` written at ``parameters[i].path``.

        ``config`` may be any nesting of dataclasses, plain objects, dicts, lists, tuples and 1-D
        arrays; it is never modified. Values are written as ``float``. Dataclasses along each
        path have their ``__post_init__`` checks re-run.

        Raises
        ------
        ValueError
            If ``x`` has the wrong shape or non-finite entries, or a path segment does not exist
            (the message names it), or the value at a path is not a number.
        """
        arr = self._check_shape(x, "x")
        if arr.ndim != 1:
            raise ValueError(f"x must have shape ({len(self)},), got {arr.shape}")
        if not np.all(np.isfinite(arr)):
            raise ValueError(f"x has non-finite entries: {arr}")
        out = copy.deepcopy(config)
        for p, value in zip(self._parameters, arr, strict=True):
            out = _set_in(out, p.path.split("."), float(value), p.path, "<root>")
        return out

    # -- YAML ------------------------------------------------------------------------------------
    def to_dict(self) -> dict[str, list[dict[str, Any]]]:
        return {"parameters": [p.to_dict() for p in self._parameters]}

    def to_yaml(self, path: str | Path | None = None) -> str:
        """YAML text ``{parameters: [{name, path, lower, upper, ...}, ...]}``.

        Also written to ``path`` (atomically) when given.
        """
        text = yaml.safe_dump(self.to_dict(), sort_keys=False)
        if path is not None:
            from scooter_drake.io import atomic_write

            with atomic_write(path) as handle:
                handle.write(text)
        return text

    @classmethod
    def from_yaml(cls, source: str | Path) -> ParameterSet:
        """Read a parameter set from a YAML file path or YAML text.

        The document is either a list of parameter mappings or a mapping with key
        ``parameters`` holding that list; unknown or missing keys in a parameter, a key written
        twice and YAML syntax errors raise ``ValueError`` naming the file and the entry.
        """
        from scooter_drake import yaml_io

        if isinstance(source, Path) or (
            isinstance(source, str) and "\n" not in source and Path(source).is_file()
        ):
            where = str(source)
            data = yaml_io.load(source)
        else:
            where = "parameter YAML"
            data = yaml_io.parse(str(source), where)
        if isinstance(data, Mapping):
            unknown = sorted(set(data) - {"parameters"})
            if "parameters" not in data or unknown:
                raise ValueError(
                    f"{where}: a parameter YAML mapping holds one key, 'parameters' (a list)"
                    + (f"; unknown key(s) {unknown}" if unknown else "")
                )
            data = data["parameters"]
        if not isinstance(data, list) or not data:
            raise ValueError(f"{where}: expected a non-empty list of parameters, got {data!r}")
        fields = dataclasses.fields(Parameter)
        known = {f.name for f in fields}
        required = [f.name for f in fields if f.default is dataclasses.MISSING]
        items = []
        for i, entry in enumerate(data):
            label = f"{where}: parameter #{i}"
            if not isinstance(entry, Mapping):
                raise ValueError(f"{label} is not a mapping: {entry!r}")
            unknown = sorted(set(entry) - known)
            if unknown:
                raise ValueError(f"{label} has unknown keys {unknown}; known: {sorted(known)}")
            missing = [k for k in required if k not in entry]
            if missing:
                raise ValueError(f"{label} lacks the key(s) {missing}")
            try:
                items.append(Parameter(**entry))
            except ValueError as err:
                raise ValueError(f"{label}: {err}") from None
        try:
            return cls(items)
        except ValueError as err:
            raise ValueError(f"{where}: {err}") from None
