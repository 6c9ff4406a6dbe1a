"""No traceback reaches a user: every sub-command against bad arguments and bad files.

Each case gives exit code 2 and exactly one line on stderr naming the file, the field or the
value, before any long simulation starts. The cases run in-process (``cli.main``), a few also
as real processes; a simulation that diverges gives exit code 1 and one line. Hypothesis
mutates valid files (a config, a sidecar, a sweep spec, a parameter set) and the arguments;
a longer run of it is marked slow.
"""

from __future__ import annotations

import contextlib
import io
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from tiny_data import SIGNALS

from scooter_drake.cli import main


@pytest.fixture(scope="module")
def files(tiny_files, tmp_path_factory):
    """The tiny data set and valid inputs (never modified: cases corrupt copies), and an
    output that exists."""
    found = dict(tiny_files)
    found["taken"] = tmp_path_factory.mktemp("fuzz") / "taken.csv"
    found["taken"].write_text("x\n")
    return found


def cli(argv) -> tuple[int, str, str]:
    """``main(argv)`` in this process: exit code, stdout, stderr."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main([str(a) for a in argv])
    return code, out.getvalue(), err.getvalue()


def one_line(err: str) -> str:
    lines = [line for line in err.splitlines() if line.strip()]
    assert "Traceback" not in err, err
    assert len(lines) == 1, f"expected one line on stderr, got {len(lines)}:\n{err}"
    return lines[0]


# --------------------------------------------------------------------------------------------
# Bad inputs: (id, arguments built from the files and a scratch folder, words of the message)


def _copy(files, tmp: Path) -> Path:
    return Path(shutil.copytree(files["dataset"], tmp / "data"))


def _edit(path: Path, old: str, new: str) -> None:
    text = path.read_text()
    assert old in text, (old, path)
    path.write_text(text.replace(old, new, 1))


def _write(tmp: Path, name: str, text: str | bytes) -> Path:
    path = tmp / name
    path.write_bytes(text if isinstance(text, bytes) else text.encode())
    return path


def _cell(path: Path, row: int, column: int, value: str) -> None:
    """Set one cell of a CSV file (``row`` 0 is the header)."""
    lines = path.read_text().splitlines()
    cells = lines[row].split(",")
    cells[column] = value
    lines[row] = ",".join(cells)
    path.write_text("\n".join(lines) + "\n")


def _recode(path: Path, encoding: str) -> None:
    path.write_bytes(path.read_text().encode(encoding))


def _cut(path: Path, size: int) -> None:
    path.write_bytes(path.read_bytes()[:size])


def _data(edit):
    """A copy of the data set changed by ``edit(folder)``."""

    def build(files, tmp):
        folder = _copy(files, tmp)
        edit(folder)
        return folder

    return build


def _config(text):
    return lambda files, tmp: _write(tmp, "config.yaml", text)


def _spec(data):
    return lambda files, tmp: _write(
        tmp, "spec.yaml", data if isinstance(data, str) else yaml.dump(data)
    )


def _parameters(text):
    return lambda files, tmp: _write(tmp, "parameters.yaml", text)


DUP_SIDECAR = _data(
    lambda d: _edit(d / "heavy_1.yaml", "repetition: 1\n", "repetition: 1\nrepetition: 2\n")
)
OK = {"parameters": [{"name": "braking_level", "values": [0.5]}]}
TUNE = ["--signals", *SIGNALS, "--levels", "medium", "--workers", "1"]


def simulate(build):
    return lambda f, t: ["simulate", "--config", build(f, t), "--out", t / "run.csv"]


def check(build):
    return lambda f, t: ["check", build(f, t)]


def sweep(build, *extra):
    return lambda f, t: ["sweep", build(f, t), "--out", t / "s.parquet", *extra]


def _after(prepare, argv):
    """``argv`` once ``prepare(files, tmp)`` has written its files."""

    def build(f, t):
        prepare(f, t)
        return argv(f, t)

    return build


def _stale_log(files, tmp: Path) -> Path:
    """An output whose evaluation log was written for another problem."""
    _write(tmp, "tuned.evaluations.problem", "0000\n")
    _write(tmp, "tuned.evaluations.jsonl", '{"x": [1.0], "cost": 1.0}\n')
    return tmp / "tuned.yaml"


def validate(out):
    return lambda f, t: ["validate", f["dataset"], "--model", f["model"], "--out", out(f, t)]


def diagnose(*args):
    return lambda f, t: ["diagnose", f["dataset"], "--out", t / "d", *args]


def tune_with(**options):
    def argv(f, t):
        args = ["tune", f["dataset"], "--model", f["model"], "--parameters", f["parameters"]]
        args += ["--out", t / "tuned.yaml", *TUNE]
        for key, build in options.items():
            value = build(f, t) if callable(build) else build
            args += [f"--{key}", *(value if isinstance(value, list) else [value])]
        return args

    return argv


CASES = [
    # simulate: the config file and the options
    (
        "simulate-yaml-syntax",
        simulate(_config("maneuver: {braking_level: 0.2\nnumerics: [\n")),
        ["config.yaml", "line 2", "column"],
    ),
    (
        "simulate-key-twice",
        simulate(_config("maneuver: {braking_level: 0.5}\nmaneuver: {braking_s: 2}\n")),
        ["config.yaml", "'maneuver' written twice"],
    ),
    (
        "simulate-unknown-key",
        simulate(_config("maneuver: {braking_levle: 0.5}\n")),
        ["maneuver.braking_levle"],
    ),
    (
        "simulate-wrong-type",
        simulate(_config("maneuver: {braking_level: abc}\n")),
        ["maneuver.braking_level", "'abc'"],
    ),
    (
        "simulate-nan-time-step",
        simulate(_config("numerics: {time_step_s: .nan}\n")),
        ["time_step_s", "nan"],
    ),
    (
        "simulate-out-of-range",
        simulate(_config("maneuver: {braking_level: 1.5}\n")),
        ["braking_level = 1.5"],
    ),
    ("simulate-gravity", simulate(_config("gravity_mps2: -9.81\n")), ["gravity_mps2 = -9.81"]),
    (
        "simulate-negative-damping",  # was a Drake abort (assertion in set_controller_gains)
        simulate(_config("model: {rider: anatomical, rider_extra_damping_s: -1}\n")),
        ["rider_extra_damping_s = -1"],
    ),
    (
        "simulate-com-of-two-numbers",  # was an internal error in RigidTransform
        simulate(_config("model: {lumped_rider_com_in_deck_m: [0.0, 1.0]}\n")),
        ["lumped_rider_com_in_deck_m = [0.0, 1.0]"],
    ),
    (
        "simulate-tiny-check-period",  # was a run of 2.5e10 checks
        simulate(_config("numerics: {divergence_check_s: 1.0e-9}\n")),
        ["divergence_check_s = 1e-09"],
    ),
    (
        "simulate-maneuver-of-a-year",
        simulate(_config("maneuver: {braking_s: 3.2e7}\n")),
        ["at most 3600 s"],
    ),
    ("simulate-empty-config", simulate(_config("")), ["config.yaml", "empty"]),
    ("simulate-config-list", simulate(_config("- 1\n- 2\n")), ["config.yaml", "list"]),
    (
        "simulate-latin1-config",
        simulate(_config("# caf\xe9\nmaneuver: {}\n".encode("latin-1"))),
        ["config.yaml", "not UTF-8"],
    ),
    (
        "simulate-missing-config",
        lambda f, t: ["simulate", "--config", t / "none.yaml"],
        ["none.yaml", "not found"],
    ),
    (
        "simulate-missing-model-file",
        simulate(_config("model: {tyre_file: no.tir}\n")),
        ["model.tyre_file", "no.tir"],
    ),
    ("simulate-unknown-effect", simulate(_config("effects: {warp_drive: {}}\n")), ["warp_drive"]),
    (
        "simulate-time-step-option",
        lambda f, t: ["simulate", "--time-step", "0.2", "--out", t / "r.csv"],
        ["time_step_s = 0.2"],
    ),
    (
        "simulate-braking-option",
        lambda f, t: ["simulate", "--braking", "1.5"],
        ["--braking", "[0, 1]"],
    ),
    (
        "simulate-bad-figure",
        lambda f, t: ["simulate", "--figure", t / "f.txt"],
        ["--figure", "f.txt"],
    ),
    (
        "simulate-unwritable-out",
        lambda f, t: ["simulate", "--out", f["model"] / "run.csv"],
        ["model.yaml", "not a folder"],
    ),
    (
        "simulate-out-exists",
        lambda f, t: ["simulate", "--out", f["taken"]],
        ["taken.csv", "exists"],
    ),
    (
        "simulate-figure-exists",
        lambda f, t: ["simulate", "--out", t / "r.csv", "--figure", _write(t, "f.png", "x")],
        ["f.png", "exists"],
    ),
    ("no-subcommand-bad-option", lambda f, t: ["--rider", "robot"], ["--rider", "robot"]),
    # check: the data set's files
    (
        "check-sidecar-key-twice",
        check(DUP_SIDECAR),
        ["heavy_1.yaml", "repetition", "written twice"],
    ),
    (
        "check-sidecar-syntax",
        check(_data(lambda d: _edit(d / "heavy_1.yaml", "run_id: heavy_1", "run_id: [heavy_1"))),
        ["heavy_1.yaml", "line", "column"],
    ),
    (
        "check-sidecar-utf16",
        check(_data(lambda d: _recode(d / "heavy_1.yaml", "utf-16"))),
        ["heavy_1.yaml", "not UTF-8"],
    ),
    (
        "check-sidecar-control-char",
        check(_data(lambda d: _edit(d / "heavy_1.yaml", "run_id: heavy_1", "run_id: heavy\x07_1"))),
        ["heavy_1.yaml", "not allowed"],
    ),
    (
        "check-sidecar-unknown-key",
        check(_data(lambda d: _edit(d / "heavy_1.yaml", "run_id:", "colour: red\nrun_id:"))),
        ["colour", "red"],
    ),
    (
        "check-sidecar-empty",
        check(_data(lambda d: (d / "heavy_1.yaml").write_text(""))),
        ["heavy_1.yaml", "mapping"],
    ),
    (
        "check-sidecar-missing",
        check(_data(lambda d: (d / "heavy_1.yaml").unlink())),
        ["heavy_1.yaml", "missing"],
    ),
    (
        "check-wrong-level",
        check(
            _data(
                lambda d: _edit(
                    d / "heavy_1.yaml", "braking_level: heavy", "braking_level: extreme"
                )
            )
        ),
        ["braking_level", "extreme"],
    ),
    (
        "check-onset-outside",
        check(_data(lambda d: _edit(d / "heavy_1.yaml", "t_brake_s: ", "t_brake_s: 99.0 #"))),
        ["t_brake_s", "99.0"],
    ),
    (
        "check-declared-rate",
        check(
            _data(
                lambda d: _edit(
                    d / "heavy_1.yaml", "sampling_rate_hz: 200.0", "sampling_rate_hz: 100.0"
                )
            )
        ),
        ["sampling_rate_hz", "100.0"],
    ),
    (
        "check-empty-csv",
        check(_data(lambda d: (d / "heavy_1.csv").write_text(""))),
        ["heavy_1.csv", "empty"],
    ),
    (
        "check-truncated-csv",
        check(_data(lambda d: _cut(d / "heavy_1.csv", 40000))),
        ["heavy_1.csv", "row"],
    ),
    (
        "check-infinite-value",
        check(_data(lambda d: _cell(d / "heavy_1.csv", 12, 3, "inf"))),
        ["heavy_1.csv", "ax_deck_mps2", "inf"],
    ),
    (
        "check-text-in-a-cell",
        check(_data(lambda d: _cell(d / "heavy_1.csv", 30, 1, "fast"))),
        ["heavy_1.csv", "omega_front_radps", "fast"],
    ),
    (
        "check-duplicated-column",
        check(_data(lambda d: _edit(d / "heavy_1.csv", "omega_rear_radps", "omega_front_radps"))),
        ["omega_front_radps", "duplicated"],
    ),
    (
        "check-time-gap",
        check(_data(lambda d: _edit(d / "heavy_1.csv", "\n0.1,", "\n0.2,"))),
        ["time_s"],
    ),
    (
        "check-junk-parquet",
        check(_data(lambda d: (d / "heavy_1.csv").rename(d / "heavy_1.parquet"))),
        ["heavy_1.parquet", "Parquet"],
    ),
    (
        "check-orphan-sidecar",
        check(_data(lambda d: (d / "extra.yaml").write_text("run_id: x\n"))),
        ["extra.yaml", "without a data file"],
    ),
    (
        "check-dataset-yaml-twice",
        check(_data(lambda d: (d / "dataset.yaml").write_text("name: a\nname: b\n"))),
        ["dataset.yaml", "'name' written twice"],
    ),
    (
        "check-duplicate-run-id",
        check(_data(lambda d: _edit(d / "medium_1.yaml", "run_id: medium_1", "run_id: heavy_1"))),
        ["run_id", "heavy_1"],
    ),
    ("check-missing-folder", lambda f, t: ["check", t / "nowhere"], ["nowhere"]),
    ("check-empty-folder", lambda f, t: ["check", t], ["no run files"]),
    # rig
    ("rig-repetitions", lambda f, t: ["rig", "--repetitions", "0"], ["--repetitions", "'0'"]),
    ("rig-negative-seed", lambda f, t: ["rig", "--seed", "-1"], ["--seed", "'-1'"]),
    (
        "rig-config-key-twice",
        lambda f, t: [
            "rig",
            "--config",
            _config("numerics: {}\nnumerics: {}\n")(f, t),
            "--out",
            t / "rig",
        ],
        ["config.yaml", "written twice"],
    ),
    (
        "rig-out-is-a-file",
        lambda f, t: ["rig", "--out", f["model"]],
        ["model.yaml", "not a folder"],
    ),
    (
        "rig-out-holds-other-files",
        lambda f, t: ["rig", "--out", f["model"].parent],
        ["holds other files"],
    ),
    ("rig-out-holds-a-data-set", lambda f, t: ["rig", "--out", f["dataset"]], ["exists"]),
    # tune
    ("tune-population", tune_with(population="1"), ["--population", "'1'"]),
    (
        "tune-population-not-ga",
        tune_with(solver="bobyqa", population="10"),
        ["--population", "ga-ps"],
    ),
    ("tune-unknown-signal", tune_with(signals=["ax_deck_g"]), ["--signals", "ax_deck_g"]),
    (
        "tune-signal-twice",
        tune_with(signals=["ax_deck_mps2", "ax_deck_mps2"]),
        ["ax_deck_mps2", "twice"],
    ),
    ("tune-missing-level", tune_with(levels="light"), ["no run at level", "light"]),
    ("tune-bad-level", tune_with(levels="extreme"), ["--levels", "extreme"]),
    ("tune-scheduler", tune_with(scheduler="nonsense"), ["--scheduler", "nonsense"]),
    (
        "tune-parameters-syntax",
        tune_with(parameters=_parameters("parameters:\n  - {name: a, path: b\n")),
        ["parameters.yaml", "line"],
    ),
    (
        "tune-parameters-key-twice",
        tune_with(
            parameters=_parameters(
                "parameters:\n  - {name: a, name: b, path: c, lower: 0, upper: 1}\n"
            )
        ),
        ["parameters.yaml", "'name' written twice"],
    ),
    (
        "tune-parameters-missing-key",
        tune_with(parameters=_parameters("parameters:\n  - {name: a, lower: 0, upper: 1}\n")),
        ["parameters.yaml", "path"],
    ),
    (
        "tune-parameters-bounds",
        tune_with(
            parameters=_parameters("- {name: a, path: powertrain.fade_kmh, lower: 2, upper: 1}\n")
        ),
        ["parameters.yaml", "lower < upper"],
    ),
    (
        "tune-parameter-path",
        tune_with(
            parameters=_parameters("- {name: a, path: powertrain.warp, lower: 0, upper: 1}\n")
        ),
        ["powertrain.warp"],
    ),
    (
        "tune-model-nan",
        tune_with(model=_config("powertrain: {rear_brake_torque_Nm: .nan}\n")),
        ["config.yaml", "rear_brake_torque_Nm", "nan"],
    ),
    (
        "tune-sidecar-key-twice",
        lambda f, t: [
            "tune",
            DUP_SIDECAR(f, t),
            "--model",
            f["model"],
            "--out",
            t / "x.yaml",
            *TUNE,
        ],
        ["heavy_1.yaml", "written twice"],
    ),
    (
        "tune-out-in-data-set",
        tune_with(out=lambda f, t: f["dataset"] / "tuned.yaml"),
        ["inside the data set"],
    ),
    (
        "tune-out-is-model",
        tune_with(out=lambda f, t: f["model"], overwrite=[]),
        ["model.yaml", "is an input"],
    ),
    ("tune-out-not-yaml", tune_with(out=lambda f, t: t / "tuned.csv"), ["--out", "tuned.csv"]),
    ("tune-log-of-another-problem", tune_with(out=_stale_log), ["another tuning problem"]),
    (
        "tune-log-malformed",
        tune_with(out=lambda f, t: _write(t, "x.evaluations.jsonl", "{x\n").with_name("x.yaml")),
        ["x.evaluations.jsonl:1", "malformed"],
    ),
    # validate
    (
        "validate-report-exists",
        validate(lambda f, t: _write(t, "report.md", "x").parent),
        ["report.md", "exists"],
    ),
    ("validate-out-is-data-set", validate(lambda f, t: f["dataset"]), ["is the data set folder"]),
    (
        "validate-missing-data-set",
        lambda f, t: ["validate", t / "nowhere", "--out", t / "v"],
        ["nowhere", "not a folder"],
    ),
    (
        "validate-missing-model",
        lambda f, t: [*validate(lambda f, t: t / "v")(f, t), "--model", t / "none.yaml"],
        ["none.yaml", "not found"],
    ),
    ("validate-absent-signal", validate(lambda f, t: t / "v"), ["gyro_trunk_y_radps", "absent"]),
    # diagnose
    (
        "diagnose-unknown-candidate",
        diagnose("--candidates", "not_an_effect"),
        ["--candidates", "not_an_effect"],
    ),
    (
        "diagnose-candidate-twice",
        diagnose("--candidates", "aero_drag", "aero_drag"),
        ["aero_drag", "twice"],
    ),
    ("diagnose-max-effects", diagnose("--max-effects", "0"), ["--max-effects", "'0'"]),
    ("diagnose-workers", diagnose("--workers", "-2"), ["--workers", "'-2'"]),
    (
        "diagnose-out-is-data-set",
        lambda f, t: ["diagnose", f["dataset"], "--out", f["dataset"]],
        ["is the data set folder"],
    ),
    (
        "diagnose-missing-fit-level",
        lambda f, t: [*diagnose("--fit-levels", "light")(f, t), "--model", f["model"]],
        ["data: --fit-levels light", "heavy, medium"],
    ),
    (
        "diagnose-sidecar-key-twice",
        lambda f, t: ["diagnose", DUP_SIDECAR(f, t), "--model", f["model"], "--out", t / "d"],
        ["heavy_1.yaml", "written twice"],
    ),
    # sweep
    (
        "sweep-yaml-syntax",
        sweep(_spec("parameters: [{name: braking_level\n")),
        ["spec.yaml", "line"],
    ),
    (
        "sweep-key-twice",
        sweep(_spec("parameters: []\nparameters: []\n")),
        ["spec.yaml", "'parameters' written twice"],
    ),
    ("sweep-unknown-key", sweep(_spec({**OK, "desing": "grid"})), ["desing"]),
    (
        "sweep-base-wrong-type",
        sweep(_spec({**OK, "base": {"maneuver": {"braking_s": "long"}}})),
        ["base", "maneuver.braking_s", "'long'"],
    ),
    (
        "sweep-base-file-syntax",
        sweep(
            lambda f, t: _write(
                t, "spec.yaml", yaml.dump({**OK, "base": str(_config("a: [\n")(f, t))})
            )
        ),
        ["config.yaml", "line"],
    ),
    (
        "sweep-nan-value",
        sweep(_spec({"parameters": [{"name": "braking_level", "values": [float("nan")]}]})),
        ["braking_level", "nan"],
    ),
    (
        "sweep-huge-linspace",
        sweep(_spec({"parameters": [{"name": "braking_level", "linspace": [0, 1, 10**9]}]})),
        ["linspace count", "1000000000"],
    ),
    (
        "sweep-unknown-metric",
        sweep(_spec({**OK, "metrics": ["speed_of_light"]})),
        ["speed_of_light"],
    ),
    (
        "sweep-random-without-samples",
        sweep(
            _spec({"design": "random", "parameters": [{"name": "braking_level", "values": [0.5]}]})
        ),
        ["samples"],
    ),
    ("sweep-missing-spec", sweep(lambda f, t: t / "none.yaml"), ["none.yaml", "not found"]),
    (
        "sweep-out-exists",
        lambda f, t: ["sweep", f["spec"], "--out", f["taken"]],
        ["taken.csv", "exists"],
    ),
    ("sweep-workers", sweep(_spec(OK), "--workers", "0"), ["--workers", "'0'"]),
    (
        "sweep-log-not-utf8",
        _after(lambda f, t: _write(t, "s.parquet.runs.jsonl", b"\xff\n"), sweep(_spec(OK))),
        ["s.parquet.runs.jsonl", "not UTF-8"],
    ),
    (
        "sweep-scheduler",
        sweep(_spec(OK), "--scheduler", "tcp://host"),
        ["--scheduler", "tcp://host"],
    ),
]


def test_the_harness_covers_every_sub_command_with_40_cases():
    commands = {case[0].split("-")[0] for case in CASES}
    assert commands >= {"simulate", "check", "rig", "tune", "validate", "diagnose", "sweep"}
    assert len({case[0] for case in CASES}) == len(CASES) >= 40


@pytest.mark.parametrize(("argv", "words"), [c[1:] for c in CASES], ids=[c[0] for c in CASES])
def test_bad_input_gives_exit_2_and_one_line(files, tmp_path, argv, words):
    code, _, err = cli(argv(files, tmp_path))
    line = one_line(err)
    assert code == 2, line
    assert line.startswith("scooter-drake")
    for word in words:
        assert word in line, f"{word!r} not in {line!r}"


def test_inputs_are_untouched_by_the_cases(files):
    """The shared inputs are read, never written (the cases corrupt copies)."""
    assert (files["dataset"] / "heavy_1.yaml").read_text().count("repetition:") == 1
    assert yaml.safe_load(files["model"].read_text())["maneuver"]["standstill_s"] == 1.0


def test_a_diverging_simulation_gives_exit_1_and_one_line(tmp_path):
    config = _write(
        tmp_path,
        "runaway.yaml",
        "maneuver: {standstill_s: 0.2, throttle_ramp_s: 0.1, acceleration_s: 3.0, braking_s: 0.5}\n"
        "powertrain: {motor_peak_torque_Nm: 5000, motor_peak_power_W: 1e7,\n"
        "  cutoff_speed_kmh: 400}\n",
    )
    code, _, err = cli(["simulate", "--config", config, "--out", tmp_path / "r.csv"])
    line = one_line(err)
    assert code == 1 and "diverged" in line and "exceeds the bound" in line
    assert not (tmp_path / "r.csv").exists()


@pytest.mark.parametrize(
    ("case", "words"),
    [
        ("simulate-yaml-syntax", ["line 2"]),
        ("diagnose-unknown-candidate", ["not_an_effect"]),
        ("check-sidecar-key-twice", ["written twice"]),
    ],
)
def test_the_issue_cases_in_a_real_process(files, tmp_path, case, words):
    argv = next(c[1] for c in CASES if c[0] == case)(files, tmp_path)
    command = [sys.executable, "-m", "scooter_drake.cli", *map(str, argv)]
    result = subprocess.run(command, capture_output=True, text=True, timeout=120)
    assert result.returncode == 2, result.stderr
    line = one_line(result.stderr)
    assert all(word in line for word in words), line


# --------------------------------------------------------------------------------------------
# Hypothesis: mutated files and arguments


YAML_BITS = st.sampled_from(
    [":", ": ", "-", "- ", "[", "]", "{", "}", ",", "#", "&a", "*a", "!", "!!int", "|", ">",
     "'", '"', "%", "@", "\t", "\n", "  ", "\x00", "\xe9", "nan", ".inf", "-1", "1e9", "true",
     "null", "~", "x", "0x10", "<<: *a"]
)  # fmt: skip


@st.composite
def mutated(draw, text: str) -> bytes:
    """``text`` with one to three edits: an insertion, a deletion, a line written twice or
    a cut (a truncated file); sometimes re-encoded as Latin-1."""
    for _ in range(draw(st.integers(1, 3))):
        at = draw(st.integers(0, len(text)))
        kind = draw(st.sampled_from(["insert", "delete", "twice", "cut"]))
        if kind == "insert":
            text = text[:at] + draw(YAML_BITS) + text[at:]
        elif kind == "delete":
            text = text[:at] + text[at + draw(st.integers(1, 8)) :]
        elif kind == "twice":
            lines = text.splitlines(keepends=True) or [""]
            k = draw(st.integers(0, len(lines) - 1))
            text = "".join(lines[: k + 1] + lines[k:])
        else:
            text = text[:at]
    encoding = draw(st.sampled_from(["utf-8", "utf-8", "utf-8", "latin-1"]))
    return text.encode(encoding, errors="replace")


def _fuzz_file(files, tmp: Path, which: str, data: bytes) -> list:
    """The command reading the mutated file ``which``; its output exists (never simulates)."""
    if which == "config":
        path = _write(tmp, "config.yaml", data)
        return ["simulate", "--config", path, "--out", files["taken"]]
    if which == "spec":
        path = _write(tmp, "spec.yaml", data)
        return ["sweep", path, "--out", files["taken"]]
    if which == "sidecar":
        folder = tmp / "data"
        if not folder.exists():
            _copy(files, tmp)
        (folder / "heavy_1.yaml").write_bytes(data)
        return ["check", folder]
    path = _write(tmp, "parameters.yaml", data)  # read before any simulation, then refused
    return ["tune", files["dataset"], "--parameters", path, "--model", files["model"],
            "--out", tmp / "t.yaml", "--signals", *SIGNALS, "--levels", "light"]  # fmt: skip


SOURCES = {
    "config": lambda f: f["model"].read_text(),
    "spec": lambda f: f["spec"].read_text(),
    "sidecar": lambda f: (f["dataset"] / "heavy_1.yaml").read_text(),
    "parameters": lambda f: f["parameters"].read_text(),
}


def _fuzz_files(files, tmp_path, data):
    which = data.draw(st.sampled_from(sorted(SOURCES)))
    argv = _fuzz_file(files, tmp_path, which, data.draw(mutated(SOURCES[which](files))))
    code, _, err = cli(argv)
    assert code in (0, 2), err
    if code == 2:
        one_line(err)
    else:
        assert which == "sidecar" and not err  # a harmless edit: the data set is valid


FUZZ = settings(deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])


@settings(FUZZ, max_examples=40)
@given(data=st.data())
def test_mutated_files_never_give_a_traceback(files, tmp_path, data):
    _fuzz_files(files, tmp_path, data)


@pytest.mark.slow
@settings(FUZZ, max_examples=1500)
@given(data=st.data())
def test_mutated_files_never_give_a_traceback_long(files, tmp_path, data):
    _fuzz_files(files, tmp_path, data)


OPTIONS = {
    "simulate": ["--braking", "--config", "--time-step", "--rider", "--figure", "--replay"],
    "check": [],
    "rig": ["--seed", "--repetitions", "--workers", "--config"],
    "tune": ["--solver", "--levels", "--seed", "--workers", "--signals", "--population",
             "--generations", "--model", "--parameters", "--scheduler"],
    "validate": ["--model", "--signals"],
    "diagnose": ["--fit-levels", "--candidates", "--workers", "--max-effects", "--onset",
                 "--model", "--no-match-speeds"],
    "sweep": ["--workers", "--scheduler", "--local-cluster", "--no-plots", "--quiet"],
}  # fmt: skip
VALUES = st.one_of(
    st.sampled_from(["0", "-1", "1.5", "nan", "inf", "1e400", "heavy", "all", "", "--", "-",
                     "ga-ps", "lumped", "tcp://x:1", "aero_drag", "ax_deck_mps2", "\x00", "é"]),
    st.text(max_size=8).filter(lambda w: not w.startswith("-")),  # no abbreviated options
)  # fmt: skip


def _blocked(files, command: str, argv: list) -> list:
    """``argv`` ending so that the command stops before any simulation: an output that exists
    (simulate, sweep) or a data set without the fitted level (tune, diagnose)."""
    data, taken = files["dataset"], files["taken"]
    tail = {
        "simulate": ["--out", taken],
        "check": [files["model"]],
        "rig": ["--out", data],
        "tune": [data, "--levels", "light", "--out", taken.with_suffix(".yaml")],
        "validate": [data, "--out", data],
        "diagnose": [data, "--fit-levels", "light", "--candidates", "warp"],
        "sweep": [files["taken"], "--out", taken],
    }[command]
    return [command, *argv, *tail]


def _fuzz_arguments(files, data):
    command = data.draw(st.sampled_from(sorted(OPTIONS)))
    words = data.draw(
        st.lists(st.one_of(st.sampled_from(OPTIONS[command] or ["-x"]), VALUES), max_size=5)
    )
    code, _, err = cli(_blocked(files, command, words))
    assert code == 2, err
    one_line(err)


@settings(FUZZ, max_examples=60)
@given(data=st.data())
def test_bad_arguments_never_give_a_traceback(files, data):
    _fuzz_arguments(files, data)


@pytest.mark.slow
@settings(FUZZ, max_examples=2000)
@given(data=st.data())
def test_bad_arguments_never_give_a_traceback_long(files, data):
    _fuzz_arguments(files, data)
