"""Tuning variables: validation, unit scaling, dotted-path writes into nested configs, YAML."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from scooter_drake.parameters import Parameter, ParameterSet, get_path, set_path


@dataclasses.dataclass
class Gain:
    p: float = 1.0
    d: float = 0.1

    def __post_init__(self):
        if self.p <= 0:
            raise ValueError(f"p = {self.p} must be > 0")


@dataclasses.dataclass(frozen=True)
class Frozen:
    k: float = 2.0


@dataclasses.dataclass
class Rider:
    gains: dict = dataclasses.field(
        default_factory=lambda: {"right_ankle_flexion": Gain(), "left_knee": Gain(5.0, 0.5)}
    )
    com: list = dataclasses.field(default_factory=lambda: [-0.08, 0.0, 1.0])
    offsets: tuple = (1.0, 2.0)
    frozen: Frozen = dataclasses.field(default_factory=Frozen)
    label: str = "lumped"


@dataclasses.dataclass
class Config:
    rider: Rider = dataclasses.field(default_factory=Rider)
    table: dict = dataclasses.field(default_factory=lambda: {"rows": [{"a": 1.0}, {"a": 2.0}]})
    gravity: float = 9.81


def three() -> ParameterSet:
    return ParameterSet(
        [
            Parameter("p_ankle", "rider.gains.right_ankle_flexion.p", 1.0, 101.0, unit="N m/rad"),
            Parameter("com_x", "rider.com.0", -0.2, 0.2, initial=-0.08, unit="m"),
            Parameter("g", "gravity", 9.0, 10.0),
        ]
    )


# -- Parameter --------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        (dict(lower=1.0, upper=1.0), "lower < upper"),
        (dict(lower=2.0, upper=1.0), "lower < upper"),
        (dict(lower=math.nan, upper=1.0), "not finite"),
        (dict(lower=0.0, upper=math.inf), "not finite"),
        (dict(lower=0.0, upper=1.0, initial=1.5), "outside the bounds"),
        (dict(lower=0.0, upper=1.0, initial=math.nan), "not finite"),
        (dict(lower="0", upper=1.0), "must be a number"),
    ],
)
def test_parameter_rejects_invalid_bounds(kwargs, match):
    with pytest.raises(ValueError, match=match):
        Parameter("a", "x.y", **kwargs)


def test_parameter_rejects_bad_names_and_paths():
    with pytest.raises(ValueError, match="non-empty"):
        Parameter("", "x", 0.0, 1.0)
    with pytest.raises(ValueError, match="empty segment"):
        Parameter("a", "x..y", 0.0, 1.0)
    with pytest.raises(ValueError, match="duplicate parameter name"):
        ParameterSet([Parameter("a", "x", 0, 1), Parameter("a", "y", 0, 1)])
    with pytest.raises(ValueError, match="duplicate parameter path"):
        ParameterSet([Parameter("a", "x", 0, 1), Parameter("b", "x", 0, 1)])
    with pytest.raises(ValueError, match="at least one"):
        ParameterSet([])


def test_parameter_start_is_initial_or_midpoint():
    ps = three()
    np.testing.assert_array_equal(ps.initial, [51.0, -0.08, 9.5])
    assert ps.names == ["p_ankle", "com_x", "g"]
    np.testing.assert_array_equal(ps.lower, [1.0, -0.2, 9.0])
    np.testing.assert_array_equal(ps.upper, [101.0, 0.2, 10.0])


# -- scaling ----------------------------------------------------------------------------------


def test_unit_scaling_hand_values():
    ps = three()
    np.testing.assert_allclose(ps.to_unit([1.0, 0.2, 9.25]), [0.0, 1.0, 0.25])
    np.testing.assert_allclose(ps.from_unit([0.5, 0.25, 1.0]), [51.0, -0.1, 10.0])
    batch = ps.from_unit(np.array([[0, 0, 0], [1, 1, 1]]))
    np.testing.assert_allclose(batch, [ps.lower, ps.upper])
    with pytest.raises(ValueError, match="shape"):
        ps.to_unit([1.0, 2.0])


@settings(max_examples=60, deadline=None)
@given(
    st.lists(
        st.tuples(
            st.floats(-1e6, 1e6, allow_nan=False),
            st.floats(1e-3, 1e6, allow_nan=False),
            st.floats(0.0, 1.0),
        ),
        min_size=1,
        max_size=6,
    )
)
def test_unit_scaling_round_trip(specs):
    ps = ParameterSet(
        [Parameter(f"p{i}", f"v.{i}", lo, lo + w) for i, (lo, w, _) in enumerate(specs)]
    )
    u = np.array([s[2] for s in specs])
    x = ps.from_unit(u)
    tol = 1e-12 * np.maximum(np.abs(ps.lower), np.abs(ps.upper))
    assert np.all(x >= ps.lower - tol) and np.all(x <= ps.upper + tol)
    # u carries the rounding of x relative to the bound width: eps |x| / (upper - lower)
    u_tol = 1e-14 * np.maximum(np.abs(ps.lower), np.abs(ps.upper)) / (ps.upper - ps.lower)
    assert np.all(np.abs(ps.to_unit(x) - u) <= u_tol + 1e-15)
    assert np.all(np.abs(ps.from_unit(ps.to_unit(x)) - x) <= 2 * tol + 1e-300)


# -- apply ------------------------------------------------------------------------------------


def test_apply_writes_nested_values_and_leaves_input_alone():
    config = Config()
    before = dataclasses.asdict(config)
    ps = three()
    new = ps.apply(config, [42.0, 0.05, 9.5])
    assert new.rider.gains["right_ankle_flexion"].p == 42.0
    assert new.rider.gains["right_ankle_flexion"].d == 0.1
    assert new.rider.com == [0.05, 0.0, 1.0]
    assert new.gravity == 9.5
    assert new.rider.gains["left_knee"] == Gain(5.0, 0.5)
    # input untouched, and nothing shared with the output
    assert dataclasses.asdict(config) == before
    assert new.rider.com is not config.rider.com
    assert new.rider.gains is not config.rider.gains
    np.testing.assert_array_equal(ps.values_in(new), [42.0, 0.05, 9.5])
    np.testing.assert_array_equal(ps.values_in(config), [1.0, -0.08, 9.81])


def test_apply_tuples_frozen_dataclasses_dict_lists_and_negative_index():
    ps = ParameterSet(
        [
            Parameter("off1", "rider.offsets.1", 0.0, 5.0),
            Parameter("k", "rider.frozen.k", 0.0, 5.0),
            Parameter("a1", "table.rows.1.a", 0.0, 5.0),
            Parameter("last", "rider.com.-1", 0.0, 5.0),
        ]
    )
    config = Config()
    new = ps.apply(config, [3.0, 4.0, 0.5, 1.5])
    assert new.rider.offsets == (1.0, 3.0)
    assert new.rider.frozen == Frozen(4.0)
    assert new.table == {"rows": [{"a": 1.0}, {"a": 0.5}]}
    assert new.rider.com == [-0.08, 0.0, 1.5]
    assert config.rider.offsets == (1.0, 2.0) and config.rider.frozen.k == 2.0
    assert config.table["rows"][1]["a"] == 2.0


def test_apply_on_plain_dicts_and_lists():
    ps = ParameterSet([Parameter("a", "0.gain.2", -1, 1), Parameter("b", "1", -1, 1)])
    data = [{"gain": [0.0, 0.0, 0.0]}, 0.0]
    assert ps.apply(data, [0.25, -0.5]) == [{"gain": [0.0, 0.0, 0.25]}, -0.5]
    assert data == [{"gain": [0.0, 0.0, 0.0]}, 0.0]
    # integer dict keys are found from their text
    assert set_path({3: 1.0}, "3", 2.0) == {3: 2.0}


@pytest.mark.parametrize(
    ("path", "match"),
    [
        ("rider.gainz.right_ankle_flexion.p", r"segment 'gainz' does not exist in Rider"),
        ("rider.gains.right_ankle.p", r"segment 'right_ankle' does not exist: the dict at "),
        ("rider.gains.right_ankle_flexion.q", r"segment 'q' does not exist in Gain"),
        ("rider.com.3", r"index '3' after 'rider.com' is out of range"),
        ("rider.com.x", r"segment 'x' after 'rider.com' must be an integer"),
        ("gravity.value", r"segment 'value' does not exist: 'gravity' is a float"),
        ("rider.label", r"holds a str"),
        ("rider.gains.left_knee", r"holds a Gain"),
    ],
)
def test_apply_errors_name_the_bad_segment(path, match):
    ps = ParameterSet([Parameter("a", path, 0.0, 1.0)])
    with pytest.raises(ValueError, match=match):
        ps.apply(Config(), [0.5])


def test_apply_reruns_dataclass_checks_and_validates_x():
    ps = ParameterSet([Parameter("p", "rider.gains.left_knee.p", -1.0, 1.0)])
    with pytest.raises(ValueError, match="must be > 0"):
        ps.apply(Config(), [-0.5])
    with pytest.raises(ValueError, match="non-finite"):
        ps.apply(Config(), [math.nan])
    with pytest.raises(ValueError, match="shape"):
        ps.apply(Config(), [0.1, 0.2])
    assert get_path(Config(), "rider.gains.left_knee.d") == 0.5


def test_apply_on_the_simulation_config():
    from scooter_drake.config import SimulationConfig

    config = SimulationConfig()
    com = list(config.model.lumped_rider_com_in_deck_m)
    ps = ParameterSet(
        [
            Parameter("rear", "powertrain.rear_brake_torque_Nm", 1.0, 100.0),
            Parameter("com_x", "model.lumped_rider_com_in_deck_m.0", -0.3, 0.3),
        ]
    )
    new = ps.apply(config, [55.0, -0.12])
    assert new.powertrain.rear_brake_torque_Nm == 55.0
    assert new.model.lumped_rider_com_in_deck_m == [-0.12, *com[1:]]
    assert config.model.lumped_rider_com_in_deck_m == com
    assert SimulationConfig().powertrain == config.powertrain  # input untouched


# -- YAML -------------------------------------------------------------------------------------


def test_yaml_round_trip(tmp_path):
    ps = three()
    path = tmp_path / "params.yaml"
    text = ps.to_yaml(path)
    assert "rider.gains.right_ankle_flexion.p" in text
    assert ParameterSet.from_yaml(path) == ps
    assert ParameterSet.from_yaml(text) == ps
    listed = "- {name: a, path: x.y, lower: 0, upper: 2, initial: 1}\n"
    assert ParameterSet.from_yaml(listed)[0] == Parameter("a", "x.y", 0.0, 2.0, 1.0)
    with pytest.raises(ValueError, match="unknown keys"):
        ParameterSet.from_yaml("- {name: a, path: x, lower: 0, upper: 1, lo: 3}\n")
    with pytest.raises(ValueError, match="lower < upper"):
        ParameterSet.from_yaml("parameters:\n- {name: a, path: x, lower: 1, upper: 0}\n")
