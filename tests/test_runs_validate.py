"""Malformed runs: every defect raises RunFormatError naming file, field, value (and row/time).

Each case starts from a small valid synthetic run (100 samples at 200 Hz, written to tmp_path)
and injects exactly one defect whose location and value are known.
"""

from __future__ import annotations

import math
import random
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from scooter_drake.runs import RunFormatError, read_run, write_run
from scooter_drake.runs.synthetic import example_run

FS = 200.0
DT = 1.0 / FS


@dataclass
class Expect:
    """Expected error: which file (``"data"`` or ``"sidecar"``), field, value, row."""

    file: str
    field: str
    value: Any
    row: int | None = None
    hint: str | None = None  # text the message must contain (e.g. the SI name)


def _valid(folder: Path, ext: str = ".csv") -> Path:
    df, meta = example_run(n_samples=100, fs_hz=FS)
    return write_run(df, meta, folder / f"run{ext}")


def _lines(path: Path) -> list[list[str]]:
    return [ln.split(",") for ln in path.read_text().splitlines()]


def _save(path: Path, rows: list[list[str]]) -> None:
    path.write_text("\n".join(",".join(r) for r in rows) + "\n")


def _set_cell(path: Path, row: int, col: str, text: str) -> None:
    rows = _lines(path)
    rows[row + 1][rows[0].index(col)] = text
    _save(path, rows)


def _rename(path: Path, old: str, new: str) -> None:
    rows = _lines(path)
    rows[0][rows[0].index(old)] = new
    _save(path, rows)


def _yaml_replace(path: Path, old: str, new: str) -> None:
    side = path.with_suffix(".yaml")
    text = side.read_text()
    assert old in text
    side.write_text(text.replace(old, new))


def _set_time(path: Path, row: int, value: float) -> None:
    _set_cell(path, row, "time_s", repr(value))


# Each case: (id, mutate(path) -> path, Expect)
def c_missing_sidecar(p):
    p.with_suffix(".yaml").unlink()
    return p


def c_malformed_yaml(p):
    p.with_suffix(".yaml").write_text("run_id: [r1\nrepetition: 1\n")
    return p


def c_yaml_not_mapping(p):
    p.with_suffix(".yaml").write_text("- a\n- b\n")
    return p


def c_missing_key(p):
    _yaml_replace(p, "rider_mass_kg: 80.0\n", "")
    return p


def c_run_id_wrong_type(p):
    _yaml_replace(p, "run_id: r1", "run_id: 17")
    return p


def c_negative_rate(p):
    _yaml_replace(p, "sampling_rate_hz: 200.0", "sampling_rate_hz: -200.0")
    return p


def c_repetition_zero(p):
    _yaml_replace(p, "repetition: 1", "repetition: 0")
    return p


def c_repetition_float(p):
    _yaml_replace(p, "repetition: 1", "repetition: 1.5")
    return p


def c_level_out_of_range(p):
    _yaml_replace(p, "braking_level: medium", "braking_level: 1.5")
    return p


def c_level_unknown_name(p):
    _yaml_replace(p, "braking_level: medium", "braking_level: extreme")
    return p


def c_unknown_key(p):
    _yaml_replace(p, "rider_mass_kg: 80.0", "rider_mass_kg: 80.0\nridermass: 81")
    return p


def c_offset_not_number(p):
    _yaml_replace(p, "trigger_offset_s: 0.0", "trigger_offset_s: abc")
    return p


def c_mass_nan(p):
    _yaml_replace(p, "rider_mass_kg: 80.0", "rider_mass_kg: .nan")
    return p


def c_t_brake_outside(p):
    _yaml_replace(p, "trigger_offset_s: 0.0", "trigger_offset_s: 0.0\nt_brake_s: 99.0")
    return p


def c_filtered_absent_column(p):
    rows = _lines(p)
    i = rows[0].index("ax_deck_mps2")
    _save(p, [r[:i] + r[i + 1 :] for r in rows])
    return p


def c_rate_mismatch(p):
    _yaml_replace(p, "sampling_rate_hz: 200.0", "sampling_rate_hz: 210.0")
    return p


def c_ax_in_g(p):
    _rename(p, "ax_deck_mps2", "ax_deck_g")
    _yaml_replace(p, "  ax_deck_mps2: butterworth", "  omega_rear_radps: butterworth")
    return p


def c_omega_rpm(p):
    _rename(p, "omega_front_radps", "omega_front_rpm")
    return p


def c_gyro_unitless(p):
    _rename(p, "gyro_shank_z_radps", "gyro_shank_z")
    return p


def c_duplicated_column(p):
    _rename(p, "gyro_trunk_y_radps", "gyro_trunk_x_radps")
    return p


def c_missing_time(p):
    _rename(p, "time_s", "time_ms")
    return p


def c_non_numeric(p):
    _set_cell(p, 5, "ax_deck_mps2", "abc")
    return p


def c_empty_cell(p):
    _set_cell(p, 8, "omega_rear_radps", "")
    return p


def c_nan(p):
    _set_cell(p, 7, "omega_rear_radps", "nan")
    return p


def c_inf(p):
    _set_cell(p, 9, "gyro_thigh_y_radps", "-inf")
    return p


def c_non_monotonic(p):
    rows = _lines(p)
    rows[11], rows[12] = rows[12], rows[11]  # data rows 10 and 11
    _save(p, rows)
    return p


def c_duplicated_time(p):
    _set_time(p, 20, 19 * DT)
    return p


def c_gap(p):
    rows = _lines(p)
    del rows[31:34]  # data rows 30, 31, 32 removed
    _save(p, rows)
    return p


def c_jitter(p):
    _set_time(p, 40, 40 * DT + 0.02 * DT)
    return p


def c_ax_impossible(p):
    _set_cell(p, 12, "ax_deck_mps2", "31.5")
    return p


def c_omega_impossible(p):
    _set_cell(p, 13, "omega_front_radps", "-301.0")
    return p


def c_gyro_impossible(p):
    _set_cell(p, 14, "gyro_forearm_x_radps", "36.0")
    return p


def c_brake_out_of_range(p):
    _set_cell(p, 15, "brake", "1.2")
    return p


def c_no_signal(p):
    rows = _lines(p)
    _save(p, [[r[0]] for r in rows])
    _yaml_replace(p, "  ax_deck_mps2: butterworth 4th order zero-phase 20 Hz\n", "")
    return p


def c_too_few_samples(p):
    _save(p, _lines(p)[:11])
    return p


def c_empty_file(p):
    p.write_text("")
    return p


def c_ragged_row(p):
    rows = _lines(p)
    rows[6].append("1.0")  # data row 5 (file line 7) has one field too many
    _save(p, rows)
    return p


def c_wrong_extension(p):
    q = p.with_suffix(".txt")
    p.rename(q)
    return q


def c_garbage_parquet(p):
    q = p.with_suffix(".parquet")
    q.write_bytes(b"PAR1 this is not parquet")
    p.with_suffix(".yaml").rename(q.with_suffix(".yaml"))
    p.unlink()
    return q


CASES = [
    ("missing sidecar", c_missing_sidecar, Expect("sidecar", "sidecar", "run.yaml")),
    ("malformed yaml", c_malformed_yaml, Expect("sidecar", "sidecar", None)),
    ("yaml not a mapping", c_yaml_not_mapping, Expect("sidecar", "sidecar", "list")),
    ("missing metadata key", c_missing_key, Expect("sidecar", "rider_mass_kg", None)),
    ("run_id wrong type", c_run_id_wrong_type, Expect("sidecar", "run_id", 17)),
    ("negative sampling rate", c_negative_rate, Expect("sidecar", "sampling_rate_hz", -200.0)),
    ("repetition < 1", c_repetition_zero, Expect("sidecar", "repetition", 0)),
    ("repetition not int", c_repetition_float, Expect("sidecar", "repetition", 1.5)),
    ("level out of range", c_level_out_of_range, Expect("sidecar", "braking_level", 1.5)),
    ("level unknown name", c_level_unknown_name, Expect("sidecar", "braking_level", "extreme")),
    ("unknown metadata key", c_unknown_key, Expect("sidecar", "ridermass", 81)),
    ("offset not a number", c_offset_not_number, Expect("sidecar", "trigger_offset_s", "abc")),
    ("mass NaN", c_mass_nan, Expect("sidecar", "rider_mass_kg", math.nan)),
    ("t_brake outside record", c_t_brake_outside, Expect("sidecar", "t_brake_s", 99.0)),
    (
        "filtered column absent",
        c_filtered_absent_column,
        Expect("sidecar", "filtered", "ax_deck_mps2"),
    ),
    ("rate disagrees", c_rate_mismatch, Expect("sidecar", "sampling_rate_hz", 210.0)),
    ("ax in g", c_ax_in_g, Expect("data", "ax_deck_g", "ax_deck_g", hint="ax_deck_mps2")),
    (
        "omega in rpm",
        c_omega_rpm,
        Expect("data", "omega_front_rpm", "omega_front_rpm", hint="omega_front_radps"),
    ),
    (
        "gyro unit-less",
        c_gyro_unitless,
        Expect("data", "gyro_shank_z", "gyro_shank_z", hint="gyro_shank_z_radps"),
    ),
    (
        "duplicated column",
        c_duplicated_column,
        Expect("data", "gyro_trunk_x_radps", "gyro_trunk_x_radps"),
    ),
    ("missing time_s", c_missing_time, Expect("data", "time_ms", "time_ms", hint="time_s")),
    ("non-numeric cell", c_non_numeric, Expect("data", "ax_deck_mps2", "abc", row=5)),
    ("empty cell", c_empty_cell, Expect("data", "omega_rear_radps", "", row=8)),
    ("NaN cell", c_nan, Expect("data", "omega_rear_radps", math.nan, row=7)),
    ("inf cell", c_inf, Expect("data", "gyro_thigh_y_radps", -math.inf, row=9)),
    ("time not increasing", c_non_monotonic, Expect("data", "time_s", 10 * DT, row=11)),
    ("duplicated timestamp", c_duplicated_time, Expect("data", "time_s", 19 * DT, row=20)),
    ("gap", c_gap, Expect("data", "time_s", 33 * DT, row=30)),
    ("jitter", c_jitter, Expect("data", "time_s", 40 * DT + 0.02 * DT, row=40)),
    ("ax impossible", c_ax_impossible, Expect("data", "ax_deck_mps2", 31.5, row=12)),
    ("omega impossible", c_omega_impossible, Expect("data", "omega_front_radps", -301.0, row=13)),
    ("gyro impossible", c_gyro_impossible, Expect("data", "gyro_forearm_x_radps", 36.0, row=14)),
    ("brake > 1", c_brake_out_of_range, Expect("data", "brake", 1.2, row=15)),
    ("no signal column", c_no_signal, Expect("data", "columns", ["time_s"])),
    ("too few samples", c_too_few_samples, Expect("data", "time_s", 10)),
    ("empty file", c_empty_file, Expect("data", "file", "")),
    ("ragged row", c_ragged_row, Expect("data", "file", None, row=5)),
    ("wrong extension", c_wrong_extension, Expect("data", "file", ".txt")),
    ("garbage parquet", c_garbage_parquet, Expect("data", "file", None)),
]


def _same(a: Any, b: Any) -> bool:
    if isinstance(a, float) and isinstance(b, float):
        return (math.isnan(a) and math.isnan(b)) or a == b
    return a == b


@pytest.mark.parametrize(("mutate", "expect"), [c[1:] for c in CASES], ids=[c[0] for c in CASES])
def test_malformed_run_names_file_field_value(tmp_path, mutate, expect):
    path = mutate(_valid(tmp_path))
    with pytest.raises(RunFormatError) as info:
        read_run(path)
    err = info.value
    expected_file = path if expect.file == "data" else path.with_suffix(".yaml")
    assert err.file == str(expected_file)
    assert err.field == expect.field
    text = str(err)
    assert str(expected_file) in text
    assert f"'{expect.field}'" in text
    if expect.value is not None:
        assert _same(err.value, expect.value), (err.value, expect.value)
        assert repr(err.value)[:40] in text
    if expect.row is not None:
        assert err.row == expect.row
        assert f"row {expect.row}" in text
        if expect.file == "data" and expect.field != "file":
            # The time of the bad row: the bad timestamp itself for time_s defects.
            t_row = expect.value if expect.field == "time_s" else expect.row * DT
            assert err.time == pytest.approx(t_row, abs=1e-12)
            assert "time_s = " in text
    if expect.hint is not None:
        assert f"'{expect.hint}'" in text


def test_at_least_twenty_distinct_cases():
    assert len({c[0] for c in CASES}) >= 20


def test_valid_parquet_with_null_names_row(tmp_path):
    import pyarrow as pa
    import pyarrow.parquet as pq

    path = _valid(tmp_path, ".parquet")
    table = pq.read_table(path)
    col = table.column("ax_deck_mps2").to_pylist()
    col[17] = None
    i = table.column_names.index("ax_deck_mps2")
    pq.write_table(table.set_column(i, "ax_deck_mps2", pa.array(col, pa.float64())), path)
    with pytest.raises(RunFormatError) as info:
        read_run(path)
    assert (info.value.field, info.value.row) == ("ax_deck_mps2", 17)


# ---------------------------------------------------------------------------------------
# Property test: random corruptions raise RunFormatError and nothing else.
# ---------------------------------------------------------------------------------------

_BASE: dict[str, bytes] = {}


def _base_files() -> dict[str, bytes]:
    if not _BASE:
        for ext in (".csv", ".parquet"):
            with tempfile.TemporaryDirectory() as d:
                p = _valid(Path(d), ext)
                _BASE[ext] = p.read_bytes()
                _BASE["yaml"] = p.with_suffix(".yaml").read_bytes()
    return _BASE


CELL_TEXT = st.one_of(
    st.sampled_from(["nan", "NaN", "", "abc", "1e400", "-1e308", "inf", '"', "0x10", "1e5", " "]),
    st.text(max_size=6),
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
)
YAML_VALUE = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(-(10**20), 10**20),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=8),
    st.lists(st.integers(), max_size=3),
    st.sampled_from(["[", "{a: 1", "- x", "!!python/object:os.system", "*ref", "2024-01-01"]),
)
CSV_OP = st.one_of(
    st.tuples(st.just("cell"), st.integers(0, 120), st.integers(0, 30), CELL_TEXT),
    st.tuples(st.just("delete"), st.integers(0, 120)),
    st.tuples(st.just("duplicate"), st.integers(0, 120)),
    st.tuples(st.just("shuffle"), st.integers(0, 2**31)),
    st.tuples(st.just("truncate"), st.floats(0, 1)),
    st.tuples(st.just("byte"), st.floats(0, 1), st.integers(0, 255)),
)
YAML_OP = st.one_of(
    st.tuples(st.just("yset"), st.integers(0, 20), YAML_VALUE),
    st.tuples(st.just("ydel"), st.integers(0, 20)),
    st.tuples(st.just("ytext"), st.floats(0, 1), st.text(max_size=10)),
    st.tuples(st.just("ytruncate"), st.floats(0, 1)),
)


def _csv_op(data: bytes, op: tuple) -> bytes:
    lines = data.decode("utf-8", "surrogateescape").split("\n")
    kind = op[0]
    if kind == "cell":
        r = op[1] % len(lines)
        cells = lines[r].split(",")
        cells[op[2] % len(cells)] = op[3].replace("\n", " ")
        lines[r] = ",".join(cells)
    elif kind == "delete":
        del lines[op[1] % len(lines)]
    elif kind == "duplicate":
        r = op[1] % len(lines)
        lines.insert(r, lines[r])
    elif kind == "shuffle":
        body = lines[1:]
        random.Random(op[1]).shuffle(body)
        lines = lines[:1] + body
    elif kind == "truncate":
        return data[: int(op[1] * len(data))]
    elif kind == "byte":
        pos = min(int(op[1] * len(data)), len(data) - 1)
        return data[:pos] + bytes([op[2]]) + data[pos + 1 :]
    return "\n".join(lines).encode("utf-8", "surrogateescape")


def _binary_op(data: bytes, op: tuple) -> bytes:
    if op[0] == "truncate":
        return data[: int(op[1] * len(data))]
    if op[0] == "byte":
        pos = min(int(op[1] * len(data)), len(data) - 1)
        return data[:pos] + bytes([op[2]]) + data[pos + 1 :]
    return data


def _yaml_op(data: bytes, op: tuple) -> bytes:
    text = data.decode("utf-8", "surrogateescape")
    lines = text.split("\n")
    kind = op[0]
    if kind == "yset":
        r = op[1] % len(lines)
        key = lines[r].split(":")[0]
        lines[r] = f"{key}: {op[2]!r}" if not isinstance(op[2], str) else f"{key}: {op[2]}"
    elif kind == "ydel":
        del lines[op[1] % len(lines)]
    elif kind == "ytext":
        pos = int(op[1] * len(text))
        return (text[:pos] + op[2] + text[pos:]).encode("utf-8", "surrogateescape")
    elif kind == "ytruncate":
        return data[: int(op[1] * len(data))]
    return "\n".join(lines).encode("utf-8", "surrogateescape")


@settings(
    max_examples=60,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow],
    derandomize=True,
)
@given(
    ext=st.sampled_from([".csv", ".csv", ".parquet"]),
    ops=st.lists(st.one_of(CSV_OP, YAML_OP), min_size=1, max_size=3),
)
def test_random_corruptions_raise_only_run_format_error(ext, ops):
    base = _base_files()
    data, side = base[ext], base["yaml"]
    for op in ops:
        if op[0].startswith("y"):
            side = _yaml_op(side, op)
        elif ext == ".csv":
            data = _csv_op(data, op)
        else:
            data = _binary_op(data, op)
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / f"run{ext}"
        path.write_bytes(data)
        path.with_suffix(".yaml").write_bytes(side)
        try:
            run = read_run(path)
        except RunFormatError as err:
            assert err.file is not None and err.field
            return
        # Accepted: the corruption left a valid run; it must really be valid.
        assert np.isfinite(run.data.to_numpy()).all()
        assert (np.diff(run.data["time_s"].to_numpy()) > 0).all()
