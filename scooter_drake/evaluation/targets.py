"""Summary targets: named scalar values a paper reports instead of time series.

A :class:`SummaryTarget` is one reported number: the ``statistic`` (``max``, ``min``,
``time_of_max``, ``time_of_min`` or ``tau``) of one ``signal`` (a column of the shared DataFrame
contract) at one braking ``level`` (``heavy``, ``medium``, ``light``), in SI units. Target sets
live in YAML files; the package ships ``scooter_drake/data/paper_peaks.yaml`` with the 18 peak
angular velocities of section 4 of Vella, Digo, Vigliani, Multibody Syst Dyn 66 (2026) 783-808,
as two sets: ``measured`` (experiment) and ``paper_model`` (the paper's own model).

Scoring follows the u and v terms of the paper's Eq. 5, per level and signal::

    eps_u = min(|u_n - u_e| / m_e, 1),   eps_v = min(|v_n - v_e| / m_e, 1),
    m_e = max(|u_e|, |v_e|)   (Eq. 8 evaluated on the two reported peaks)

and, where a ``tau`` target is given (or both ``time_of_max`` and ``time_of_min``, from which
``tau = time_of_max - time_of_min``, Eq. 9, is derived), ``eps_tau = min(|tau_n - tau_e| /
|tau_e|, 1)``. Zero denominators follow :func:`scooter_drake.evaluation.cost.saturated_ratio`.
Times (``time_of_*``) are relative to the braking instant ``t_b`` [s].
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np
import pandas as pd

from scooter_drake import yaml_io
from scooter_drake.evaluation.cost import peak_features, saturated_ratio
from scooter_drake.schema import LEVELS, TIME

__all__ = [
    "LEVELS",
    "STATISTICS",
    "DEFAULT_TARGET_SIGNALS",
    "DEFAULT_FEATURE_WINDOW_S",
    "PAPER_PEAKS_FILE",
    "SummaryTarget",
    "TargetSet",
    "TargetScore",
    "load_target_sets",
    "load_targets",
    "features_from_simulation",
    "score_targets",
]

#: Allowed statistics of a target.
STATISTICS: tuple[str, ...] = ("max", "min", "time_of_max", "time_of_min", "tau")
#: Signals whose peaks the paper reports (trunk omega_y, thigh omega_z, shank omega_z).
DEFAULT_TARGET_SIGNALS: tuple[str, ...] = (
    "gyro_trunk_y_radps",
    "gyro_thigh_z_radps",
    "gyro_shank_z_radps",
)
#: Window after t_b over which :func:`features_from_simulation` takes peaks [s]. The paper does
#: not state the window of its reported peaks; its Table 2 uses the first 1 s of braking.
DEFAULT_FEATURE_WINDOW_S: float = 1.0
#: File name of the shipped paper targets inside the ``scooter_drake.data`` package.
PAPER_PEAKS_FILE: str = "paper_peaks.yaml"

_TERM = {"max": "eps_u", "min": "eps_v", "tau": "eps_tau"}

Key = tuple[str | None, str, str]


@dataclass(frozen=True)
class SummaryTarget:
    """One reported summary value.

    Attributes
    ----------
    name : str
        Unique name within its set, e.g. ``heavy_trunk_wy_max``.
    signal : str
        Column name of the shared DataFrame contract, e.g. ``gyro_trunk_y_radps``.
    level : str
        Braking level, one of :data:`LEVELS`.
    statistic : str
        One of :data:`STATISTICS`.
    value : float
        Value in SI units (signal unit for ``max``/``min``, s for times, relative to t_b).
    uncertainty : float or None
        Optional uncertainty (same unit); None if not reported.
    source : str
        Where the value comes from (paper section, figure).
    """

    name: str
    signal: str
    level: str
    statistic: str
    value: float
    uncertainty: float | None = None
    source: str = ""

    def __post_init__(self) -> None:
        if not self.name:
            raise ValueError("target name must be non-empty")
        if not self.signal:
            raise ValueError(f"target {self.name!r}: signal must be non-empty")
        if self.level not in LEVELS:
            raise ValueError(
                f"target {self.name!r}: level must be one of {LEVELS}, got {self.level!r}"
            )
        if self.statistic not in STATISTICS:
            raise ValueError(
                f"target {self.name!r}: statistic must be one of {STATISTICS}, "
                f"got {self.statistic!r}"
            )
        if not isinstance(self.value, int | float) or not np.isfinite(self.value):
            raise ValueError(
                f"target {self.name!r}: value must be a finite number, got {self.value!r}"
            )
        if self.uncertainty is not None and not (
            isinstance(self.uncertainty, int | float) and self.uncertainty >= 0.0
        ):
            raise ValueError(
                f"target {self.name!r}: uncertainty must be None or >= 0, got {self.uncertainty!r}"
            )

    @property
    def key(self) -> tuple[str, str, str]:
        """``(level, signal, statistic)``."""
        return (self.level, self.signal, self.statistic)


@dataclass(frozen=True)
class TargetSet:
    """A named, immutable collection of :class:`SummaryTarget` with unique names and keys.

    Attributes
    ----------
    name : str
        Set name, e.g. ``measured``.
    targets : tuple of SummaryTarget
    description : str
    """

    name: str
    targets: tuple[SummaryTarget, ...]
    description: str = ""

    def __post_init__(self) -> None:
        names = [t.name for t in self.targets]
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup:
            raise ValueError(f"target set {self.name!r} has duplicate names: {dup}")
        keys = [t.key for t in self.targets]
        dupk = sorted({k for k in keys if keys.count(k) > 1})
        if dupk:
            raise ValueError(
                f"target set {self.name!r} has duplicate (level, signal, statistic): {dupk}"
            )

    def __len__(self) -> int:
        return len(self.targets)

    @property
    def levels(self) -> tuple[str, ...]:
        """Levels present, in the order of :data:`LEVELS`."""
        present = {t.level for t in self.targets}
        return tuple(lv for lv in LEVELS if lv in present)

    def for_level(self, level: str) -> TargetSet:
        """Subset of one level."""
        if level not in LEVELS:
            raise ValueError(f"level must be one of {LEVELS}, got {level!r}")
        return TargetSet(
            name=f"{self.name}[{level}]",
            targets=tuple(t for t in self.targets if t.level == level),
            description=self.description,
        )

    def get(self, level: str, signal: str, statistic: str) -> SummaryTarget:
        """The target with this key; ``KeyError`` if absent."""
        for t in self.targets:
            if t.key == (level, signal, statistic):
                return t
        raise KeyError((level, signal, statistic))

    def to_frame(self) -> pd.DataFrame:
        """One row per target: name, signal, level, statistic, value, uncertainty, source."""
        cols = ["name", "signal", "level", "statistic", "value", "uncertainty", "source"]
        return pd.DataFrame([{c: getattr(t, c) for c in cols} for t in self.targets], columns=cols)


@dataclass(frozen=True)
class TargetScore:
    """Result of :func:`score_targets`.

    Attributes
    ----------
    table : pandas.DataFrame
        One row per scored term: ``name``, ``level``, ``signal``, ``statistic``, ``term``
        (``eps_u``, ``eps_v`` or ``eps_tau``), ``target``, ``predicted``, ``scale`` (``m_e`` or
        ``|tau_e|``) and ``eps`` (saturated at 1).
    by_level : pandas.DataFrame
        Index ``level``; columns ``eps_u``, ``eps_v``, ``eps_tau``, ``eps`` (sums) and
        ``n_terms``.
    """

    table: pd.DataFrame
    by_level: pd.DataFrame

    @property
    def total(self) -> float:
        """Sum of all scored terms (dimensionless)."""
        return float(self.table["eps"].sum())


# --------------------------------------------------------------------------------------------
# loading


def _target_from_mapping(raw: Mapping[str, object], set_name: str, index: int) -> SummaryTarget:
    if not isinstance(raw, Mapping):
        raise ValueError(f"target set {set_name!r}, entry {index}: expected a mapping, got {raw!r}")
    required = ("name", "signal", "level", "statistic", "value")
    missing = [k for k in required if k not in raw]
    if missing:
        raise ValueError(f"target set {set_name!r}, entry {index}: missing field(s) {missing}")
    unknown = sorted(set(raw) - {*required, "uncertainty", "source"})
    if unknown:
        raise ValueError(f"target set {set_name!r}, entry {index}: unknown field(s) {unknown}")
    value = raw["value"]
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ValueError(
            f"target set {set_name!r}, target {raw['name']!r}: value must be a number, "
            f"got {value!r}"
        )
    unc = raw.get("uncertainty")
    return SummaryTarget(
        name=str(raw["name"]),
        signal=str(raw["signal"]),
        level=str(raw["level"]),
        statistic=str(raw["statistic"]),
        value=float(value),
        uncertainty=None if unc is None else float(unc),  # type: ignore[arg-type]
        source=str(raw.get("source", "") or ""),
    )


def load_target_sets(path: str | Path | None = None) -> dict[str, TargetSet]:
    """Read all target sets of a YAML file.

    Parameters
    ----------
    path : str or Path or None
        YAML file with a top-level ``target_sets`` mapping of ``name -> {description,
        targets: [...]}``; None for the shipped :data:`PAPER_PEAKS_FILE`.

    Returns
    -------
    dict of str to TargetSet

    Raises
    ------
    ValueError
        If the file structure or a target is invalid (the message names the set and entry).
    """
    if path is None:
        text = resources.files("scooter_drake.data").joinpath(PAPER_PEAKS_FILE).read_text("utf-8")
        where = PAPER_PEAKS_FILE
    else:
        text = Path(path).read_text(encoding="utf-8")
        where = str(path)
    doc = yaml_io.parse(text, where)  # refuses duplicated keys, names line and column
    if not isinstance(doc, Mapping) or not isinstance(doc.get("target_sets"), Mapping):
        raise ValueError(f"{where}: expected a top-level mapping 'target_sets'")
    out: dict[str, TargetSet] = {}
    for set_name, body in doc["target_sets"].items():
        if not isinstance(body, Mapping) or not isinstance(body.get("targets"), list):
            raise ValueError(f"{where}: target set {set_name!r} needs a list 'targets'")
        targets = tuple(
            _target_from_mapping(raw, str(set_name), i) for i, raw in enumerate(body["targets"])
        )
        out[str(set_name)] = TargetSet(
            name=str(set_name),
            targets=targets,
            description=str(body.get("description", "") or "").strip(),
        )
    return out


def load_targets(set_name: str = "measured", path: str | Path | None = None) -> TargetSet:
    """Read one target set (default: the paper's ``measured`` peaks).

    Raises
    ------
    ValueError
        If ``set_name`` is not in the file.
    """
    sets = load_target_sets(path)
    if set_name not in sets:
        raise ValueError(f"no target set {set_name!r}; available: {sorted(sets)}")
    return sets[set_name]


# --------------------------------------------------------------------------------------------
# features of a simulated (or measured) run


def features_from_simulation(
    df: pd.DataFrame,
    t_b: float,
    window_s: float = DEFAULT_FEATURE_WINDOW_S,
    *,
    level: str | None = None,
    signals: Sequence[str] = DEFAULT_TARGET_SIGNALS,
) -> pd.DataFrame:
    """Summary statistics of a run over ``[t_b, t_b + window_s]``, comparable to targets.

    Peaks are those of Eq. 6, 7, 9 (:func:`scooter_drake.evaluation.cost.peak_features`, raw
    samples, first occurrence on ties).

    Parameters
    ----------
    df : pandas.DataFrame
        Run in the shared column contract (``time_s`` and the ``signals`` columns).
    t_b : float
        Braking instant [s].
    window_s : float, optional
        Window length [s]; default 1.0 s, the "first second of braking" in which the paper's
        reported peaks lie (the paper's cost uses T0 = 0.5 s instead).
    level : str or None, optional
        Braking level written into the ``level`` column (None leaves it empty, which
        :func:`score_targets` accepts when the targets hold a single level).
    signals : sequence of str, optional
        Columns, default :data:`DEFAULT_TARGET_SIGNALS`.

    Returns
    -------
    pandas.DataFrame
        Columns ``level``, ``signal``, ``statistic``, ``value``; statistics ``max``, ``min``
        (signal unit), ``time_of_max``, ``time_of_min`` (s after ``t_b``) and ``tau`` (s).

    Raises
    ------
    ValueError
        If a column is missing, ``level`` is invalid or the window holds too few samples.
    """
    if level is not None and level not in LEVELS:
        raise ValueError(f"level must be one of {LEVELS} or None, got {level!r}")
    if not np.isfinite(window_s) or window_s <= 0.0:
        raise ValueError(f"window_s must be positive, got {window_s}")
    if TIME not in df.columns:
        raise ValueError(f"DataFrame has no column {TIME!r}")
    t = df[TIME].to_numpy(dtype=float)
    rows = []
    for sig in signals:
        if sig not in df.columns:
            raise ValueError(f"DataFrame has no column {sig!r}")
        f = peak_features(t, df[sig].to_numpy(dtype=float), t_b, t_b + window_s, name=sig)
        for stat, value in (
            ("max", f.u),
            ("min", f.v),
            ("time_of_max", f.t_u - t_b),
            ("time_of_min", f.t_v - t_b),
            ("tau", f.tau),
        ):
            rows.append({"level": level, "signal": sig, "statistic": stat, "value": value})
    return pd.DataFrame(rows, columns=["level", "signal", "statistic", "value"])


# --------------------------------------------------------------------------------------------
# scoring


def _lookup_table(
    predicted: Mapping[object, float] | pd.DataFrame | TargetSet,
) -> tuple[dict[str, float], dict[Key, float]]:
    """Predicted values by target name and by (level or None, signal, statistic)."""
    by_name: dict[str, float] = {}
    by_key: dict[Key, float] = {}
    if isinstance(predicted, TargetSet):
        for t in predicted.targets:
            by_key[t.key] = t.value
        return by_name, by_key
    if isinstance(predicted, pd.DataFrame):
        if "value" not in predicted.columns:
            raise ValueError("predicted DataFrame has no column 'value'")
        has_key = {"signal", "statistic"} <= set(predicted.columns)
        if not has_key and "name" not in predicted.columns:
            raise ValueError(
                "predicted DataFrame needs columns 'signal' and 'statistic' (and optionally "
                "'level') or a column 'name'"
            )
        for _, row in predicted.iterrows():
            value = float(row["value"])
            if "name" in predicted.columns and isinstance(row["name"], str):
                by_name[row["name"]] = value
            if has_key:
                lv = row["level"] if "level" in predicted.columns else None
                lv = lv if isinstance(lv, str) else None
                by_key[(lv, str(row["signal"]), str(row["statistic"]))] = value
        return by_name, by_key
    if isinstance(predicted, Mapping):
        for k, v in predicted.items():
            if isinstance(k, str):
                by_name[k] = float(v)
            elif isinstance(k, tuple) and len(k) == 3:
                by_key[(k[0], str(k[1]), str(k[2]))] = float(v)
            elif isinstance(k, tuple) and len(k) == 2:
                by_key[(None, str(k[0]), str(k[1]))] = float(v)
            else:
                raise ValueError(
                    f"predicted key {k!r} must be a target name, (level, signal, statistic) or "
                    "(signal, statistic)"
                )
        return by_name, by_key
    raise ValueError(
        f"predicted must be a mapping, a DataFrame or a TargetSet, got {type(predicted).__name__}"
    )


class _Predictions:
    """Predicted values by target name and by key; collects the targets left without one."""

    def __init__(self, predicted: Mapping[object, float] | pd.DataFrame | TargetSet):
        self.by_name, self.by_key = _lookup_table(predicted)
        self.missing: list[str] = []

    def find(self, level: str, signal: str, statistic: str, name: str | None) -> float | None:
        if name is not None and name in self.by_name:
            return self.by_name[name]
        for key in ((level, signal, statistic), (None, signal, statistic)):
            if key in self.by_key:
                return self.by_key[key]
        return None

    def value(
        self,
        level: str,
        signal: str,
        statistic: str,
        name: str | None,
        time_names: tuple[str | None, str | None] = (None, None),
    ) -> float:
        """The prediction (a ``tau`` from predicted ``time_of_max - time_of_min`` if need be);
        NaN, and the target noted as missing, when there is none."""
        value = self.find(level, signal, statistic, name)
        if value is None and statistic == "tau":
            t_max = self.find(level, signal, "time_of_max", time_names[0])
            t_min = self.find(level, signal, "time_of_min", time_names[1])
            if t_max is not None and t_min is not None:
                value = t_max - t_min
        if value is None:
            self.missing.append(name or f"{level}/{signal}/{statistic}")
            return float("nan")
        if not np.isfinite(value):
            raise ValueError(f"predicted value for {name or (level, signal, statistic)} is {value}")
        return float(value)


_TABLE_COLUMNS = [
    "name",
    "level",
    "signal",
    "statistic",
    "term",
    "target",
    "predicted",
    "scale",
    "eps",
]


def _scored_terms(stats: Mapping[str, SummaryTarget]) -> list[tuple[str, str, float, float]]:
    """``(statistic, name, target, scale)`` of each term of one (level, signal): ``max`` and
    ``min`` over ``m_e``, then ``tau`` (given, or from the two times) over ``|tau_e|``."""
    peaks = [stats[s].value for s in ("max", "min") if s in stats]
    m_e = max(abs(p) for p in peaks) if peaks else float("nan")
    scored = [(s, stats[s].name, stats[s].value, m_e) for s in ("max", "min") if s in stats]
    if "tau" in stats:
        tau_e = stats["tau"].value
        scored.append(("tau", stats["tau"].name, tau_e, abs(tau_e)))
    elif "time_of_max" in stats and "time_of_min" in stats:
        tau_e = stats["time_of_max"].value - stats["time_of_min"].value
        name = f"{stats['time_of_max'].name}-{stats['time_of_min'].name}"
        scored.append(("tau", name, tau_e, abs(tau_e)))
    return scored


def _term_rows(
    level: str, signal: str, stats: Mapping[str, SummaryTarget], predictions: _Predictions
) -> list[dict[str, object]]:
    """The rows of :attr:`TargetScore.table` for one (level, signal)."""
    time_names = (
        stats["time_of_max"].name if "time_of_max" in stats else None,
        stats["time_of_min"].name if "time_of_min" in stats else None,
    )
    rows = []
    for stat, name, target, scale in _scored_terms(stats):
        lookup_name = name if stat != "tau" or "tau" in stats else None
        pred = predictions.value(level, signal, stat, lookup_name, time_names)
        eps = 1.0 if np.isnan(pred) else saturated_ratio(pred - target, scale)
        rows.append(
            {
                "name": name,
                "level": level,
                "signal": signal,
                "statistic": stat,
                "term": _TERM[stat],
                "target": target,
                "predicted": pred,
                "scale": scale,
                "eps": eps,
            }
        )
    return rows


def _sums_by_level(table: pd.DataFrame) -> pd.DataFrame:
    """:attr:`TargetScore.by_level` of a term table."""
    rows = []
    for level in LEVELS:
        sub = table[table["level"] == level]
        if sub.empty:
            continue
        sums = {term: float(sub.loc[sub["term"] == term, "eps"].sum()) for term in _TERM.values()}
        rows.append(
            {"level": level, **sums, "eps": float(sub["eps"].sum()), "n_terms": int(len(sub))}
        )
    columns = ["level", "eps_u", "eps_v", "eps_tau", "eps", "n_terms"]
    return pd.DataFrame(rows, columns=columns).set_index("level")


def score_targets(
    predicted: Mapping[object, float] | pd.DataFrame | TargetSet,
    targets: TargetSet,
    *,
    missing: str = "raise",
) -> TargetScore:
    """Score predicted summary values against targets with the terms of Eq. 5.

    For each (level, signal): ``max`` targets give ``eps_u``, ``min`` targets ``eps_v``, both
    normalised by ``m_e = max(|u_e|, |v_e|)`` over the available max/min targets of that pair;
    a ``tau`` target (or a ``time_of_max``/``time_of_min`` pair, giving ``tau_e = time_of_max -
    time_of_min``) gives ``eps_tau`` normalised by ``|tau_e|``. Every term is saturated at 1.

    Parameters
    ----------
    predicted : mapping, DataFrame or TargetSet
        Predicted values, looked up for each target by target ``name`` (mapping with str keys,
        or a DataFrame with a ``name`` column), else by ``(level, signal, statistic)`` (tuple
        keys, a DataFrame with those columns, e.g. from :func:`features_from_simulation`, or
        another :class:`TargetSet`). Entries without a level (``(signal, statistic)`` keys, or a
        None ``level``) match only when ``targets`` holds a single level.
    targets : TargetSet
        Reference values (e.g. ``load_targets("measured")``).
    missing : {'raise', 'saturate'}
        What to do when a target has no prediction: raise ``ValueError`` (default) or count the
        term as fully wrong (``eps = 1``, ``predicted`` NaN).

    Returns
    -------
    TargetScore
        Per-term ``table``, per-level ``by_level`` sums, and ``total``.

    Raises
    ------
    ValueError
        On missing predictions (with ``missing='raise'``), non-finite predictions, or
        level-free predictions against multi-level targets.
    """
    if missing not in ("raise", "saturate"):
        raise ValueError(f"missing must be 'raise' or 'saturate', got {missing!r}")
    predictions = _Predictions(predicted)
    if len(targets.levels) != 1 and any(k[0] is None for k in predictions.by_key):
        raise ValueError(
            "predicted values without a level can only be scored against a single-level target "
            f"set; targets hold levels {targets.levels}"
        )
    pairs: dict[tuple[str, str], dict[str, SummaryTarget]] = {}
    for t in targets.targets:
        pairs.setdefault((t.level, t.signal), {})[t.statistic] = t
    rows = []
    for (level, signal), stats in pairs.items():
        rows.extend(_term_rows(level, signal, stats, predictions))
    if predictions.missing and missing == "raise":
        raise ValueError(f"no predicted value for target(s): {predictions.missing}")
    table = pd.DataFrame(rows, columns=_TABLE_COLUMNS)
    return TargetScore(table=table, by_level=_sums_by_level(table))
