"""The one YAML loader (scooter_drake/yaml_io.py): duplicated keys, positions, schemas."""

from __future__ import annotations

import pickle
from pathlib import Path

import pytest
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st

from scooter_drake import yaml_io
from scooter_drake.config import SimulationConfig, dump_config, load_config
from scooter_drake.parameters import ParameterSet
from scooter_drake.yaml_io import YamlError

ROOT = Path(__file__).resolve().parent.parent


@pytest.mark.parametrize(
    ("text", "key", "line"),
    [
        ("a: 1\nb: 2\na: 3\n", "a", 3),
        ("outer:\n  x: 1\n  y: 2\n  x: 1\n", "x", 4),  # nested, even with the same value
        ("- {p: 1, q: 2, p: 3}\n", "p", 1),  # in a list
        ("16: a\n0x10: b\n", 16, 2),  # one key, two spellings
    ],
)
def test_a_key_written_twice_is_refused_with_its_line(text, key, line):
    with pytest.raises(YamlError) as info:
        yaml_io.parse(text, "f.yaml")
    assert info.value.key == key and info.value.line == line
    assert str(info.value).startswith(f"f.yaml: line {line}, column")
    assert "written twice" in str(info.value)


def test_merge_keys_may_be_overridden():
    text = "base: &b {a: 1, b: 2}\nrun:\n  <<: *b\n  a: 5\n"
    assert yaml_io.parse(text) == {"base": {"a": 1, "b": 2}, "run": {"a": 5, "b": 2}}


@pytest.mark.parametrize(
    ("text", "line", "column", "words"),
    [
        ("a: {b: 1\nc: 2\n", 2, 2, "syntax error"),
        ("a: [1, 2\n", 2, 1, "syntax error"),
        ("a: 1\n\tb: 2\n", 2, 1, "syntax error"),
        ("a: *nowhere\n", 1, 4, "alias"),
        ("a: b\x07c\n", 1, 5, "not allowed"),
    ],
)
def test_syntax_errors_name_the_line_and_column(text, line, column, words):
    with pytest.raises(YamlError) as info:
        yaml_io.parse(text, "f.yaml")
    assert (info.value.line, info.value.column) == (line, column)
    assert words in str(info.value) and "\n" not in str(info.value)


def test_files_that_are_not_utf8_name_the_byte(tmp_path):
    path = tmp_path / "latin.yaml"
    path.write_bytes("a: 1\nname: caf\xe9\n".encode("latin-1"))
    with pytest.raises(YamlError, match=r"latin.yaml: line 2, column 10: not UTF-8 .*0xe9"):
        yaml_io.load(path)
    with pytest.raises(FileNotFoundError):
        yaml_io.load(tmp_path / "missing.yaml")


def test_exponents_without_a_dot_are_numbers():
    assert yaml_io.parse("a: 1e-3\nb: 2E5\nc: 1.5\nd: e5\n") == {
        "a": 0.001,
        "b": 200000.0,
        "c": 1.5,
        "d": "e5",
    }


def test_errors_pickle_and_deep_documents_are_refused():
    error = pickle.loads(pickle.dumps(YamlError("f.yaml", "bad", line=3, column=4, key="k")))
    assert str(error) == "f.yaml: line 3, column 4: bad" and error.key == "k"
    with pytest.raises(YamlError, match="nest"):
        yaml_io.parse("a: " + "[" * 5000 + "]" * 5000)


def test_schema_errors_name_the_dotted_field_and_value():
    with pytest.raises(YamlError, match=r"c.yaml: maneuver.braking_level = 'abc': expected a"):
        yaml_io.check_schema({"maneuver": {"braking_level": "abc"}}, SimulationConfig, "c.yaml")
    with pytest.raises(YamlError, match=r"unknown key 'numerics.time_stp_s'"):
        yaml_io.check_schema({"numerics": {"time_stp_s": 1}}, SimulationConfig, "c.yaml")
    with pytest.raises(YamlError, match=r"model.rider_gains.knee_flexion.1 = 'x'"):
        yaml_io.check_schema(
            {"model": {"rider_gains": {"knee_flexion": [1, "x"]}}}, SimulationConfig, "c"
        )
    with pytest.raises(YamlError, match="the file is empty"):
        yaml_io.check_schema(None, SimulationConfig, "c.yaml")
    yaml_io.check_schema({"maneuver": {"braking_level": "1e-1"}}, SimulationConfig, "c.yaml")


def test_a_dumped_config_loads_back_equal(tmp_path):
    config = SimulationConfig()
    config.maneuver.braking_level = 0.25
    config.effects = {"aero_drag": {"cda_m2": 0.5}}
    path = tmp_path / "c.yaml"
    path.write_text(dump_config(config))
    assert load_config(path) == config


@pytest.mark.parametrize(
    "path",
    sorted(p for p in ROOT.glob("*/*.yaml") if p.parts[-2] in ("sdf", "experiments"))
    + [ROOT / "scooter_drake" / "data" / "paper_peaks.yaml"],
    ids=lambda p: p.name,
)
def test_every_shipped_yaml_reads_as_before(path):
    """The project's own files: no key twice, the same data as yaml.safe_load."""
    assert yaml_io.load(path) == yaml.safe_load(path.read_text())


def test_parameter_sets_name_their_file(tmp_path):
    path = tmp_path / "p.yaml"
    path.write_text("parameters:\n  - {name: a, path: x.y, lower: 0, upper: 1, lower: 2}\n")
    with pytest.raises(ValueError, match=r"p.yaml: line 2, column .*'lower' written twice"):
        ParameterSet.from_yaml(path)
    path.write_text("parameters:\n  - {name: a, lower: 0, upper: 1}\n")
    with pytest.raises(ValueError, match=r"p.yaml: parameter #0 lacks the key\(s\) \['path'\]"):
        ParameterSet.from_yaml(path)
    path.write_text("parameters:\n  - {name: a, path: x.y, lower: 1e-3, upper: 2E1}\n")
    assert ParameterSet.from_yaml(path)[0].lower == 0.001


@settings(max_examples=300, deadline=None)
@given(
    st.text(alphabet=st.sampled_from(list(":-[]{},#&*!|>'\"%@ \t\nab01.~<=?\x00\xe9")), max_size=40)
)
def test_any_text_parses_or_raises_yaml_error(text):
    try:
        yaml_io.parse(text, "f.yaml")
    except YamlError as err:
        assert str(err).startswith("f.yaml") and "\n" not in str(err)


@pytest.mark.parametrize("text", ["!!int", "!!float\n", "a: !!bool", "- !!int"])
def test_an_empty_tagged_scalar_is_a_yaml_error(text):
    """PyYAML raises IndexError / KeyError on a tag without a value (found by the CLI fuzz
    test on a fresh hypothesis database, session 17)."""
    with pytest.raises(YamlError, match=r"^f.yaml: invalid YAML value: a tagged scalar"):
        yaml_io.parse(text, "f.yaml")
