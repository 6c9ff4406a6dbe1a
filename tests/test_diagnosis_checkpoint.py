"""A killed diagnosis resumes from its checkpoint: no finished fit lost, none made twice.

The candidate fits of a diagnosis run in a child process (``rank_candidates`` with a
:class:`FitCheckpoint`, as ``diagnose`` runs them); the child is killed with SIGKILL as soon as
its first fit is on disk. Run again, it takes that fit from the checkpoint (bit-identical) and
fits only the other; run a third time, it fits nothing.
"""

import json
import os
import pickle
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest
from truth_rigs import short

CHILD = textwrap.dedent(
    """
    import json, sys
    sys.path.insert(0, {tests!r})
    from truth_rigs import short
    from scooter_drake.diagnosis.attribution import NoiseFloor, rank_candidates
    from scooter_drake.diagnosis.checkpoint import FitCheckpoint
    from scooter_drake.evaluation.prepared import prepare_run
    from scooter_drake.runs import read_dataset

    signals = ["ax_deck_mps2", "omega_front_radps", "omega_rear_radps"]
    runs = [prepare_run(r, signals, body_cutoff_hz=None, onset_from_metadata=True)
            for r in read_dataset({data!r})]
    _, _, results = rank_candidates(
        short(), runs, candidates=["brake_actuation", "road_friction"], signals=signals,
        noise=NoiseFloor.from_runs(runs, signals), workers=1, max_evaluations=5,
        refine=False, checkpoint=FitCheckpoint({folder!r}), progress=True,
    )
    print("RESULT", json.dumps({{k: [float(v) for v in r.x] for k, r in results.items()}}))
    """
)


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    truth = short()
    truth.effects = {"brake_actuation": {"dead_time_s": 0.04, "time_constant_s": 0.08}}
    folder = tmp_path_factory.mktemp("one_run")
    from scooter_drake.runs.rig import RigConfig, run_rig
    from scooter_drake.runs.sensors import RunVariation

    variation = RunVariation(braking_level_sd=0.0, initial_speed_sd_mps=0.0)
    rig = RigConfig(truth=truth, levels=("heavy",), repetitions=1, seed=3, variation=variation)
    run_rig(rig, folder, progress=False)
    return folder


def child(data, folder):
    tests = os.path.dirname(__file__)
    code = CHILD.format(tests=tests, data=str(data), folder=str(folder))
    return [sys.executable, "-c", code]


def finished(out: str) -> dict:
    (line,) = [line for line in out.splitlines() if line.startswith("RESULT ")]
    return json.loads(line[len("RESULT ") :])


def test_killed_diagnosis_resumes_without_refitting(data, tmp_path):
    folder = tmp_path / "checkpoint"
    process = subprocess.Popen(child(data, folder), stdout=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 300
    while not list(folder.glob("*.pkl")) and process.poll() is None:
        assert time.monotonic() < deadline, "no fit finished in 300 s"
        time.sleep(0.05)
    os.kill(process.pid, signal.SIGKILL)
    process.wait()
    assert process.returncode == -signal.SIGKILL, "the child finished before it was killed"
    (first,) = folder.glob("*.pkl")
    with first.open("rb") as f:
        stored = pickle.load(f)
    assert not list(folder.glob("*.tmp")), "a half-written checkpoint file was left"

    resumed = subprocess.run(child(data, folder), capture_output=True, text=True, check=True)
    assert "1 candidate fit(s) from the checkpoint, 1 to fit" in resumed.stdout
    result = finished(resumed.stdout)
    assert sorted(result) == ["brake_actuation", "road_friction"]  # none lost, none twice
    assert result[stored.name] == [float(v) for v in stored.x]  # taken, not refitted
    assert len(list(folder.glob("*.pkl"))) == 2

    again = subprocess.run(child(data, folder), capture_output=True, text=True, check=True)
    assert "2 candidate fit(s) from the checkpoint, 0 to fit" in again.stdout
    assert finished(again.stdout) == result

    # A worker killed mid-fit: the pool is started again and the fit made again, each once,
    # to the same values, none lost. The same to 1e-9, not bit for bit: a fit on a pool of two
    # and one in a single worker after the other candidate's came out 1.4e-13 s apart in one
    # fresh-clone run (session 9; a refit from another start differs by far more than 1e-9)
    killed = _kill_a_worker_of(data, tmp_path / "pool_checkpoint")
    assert killed["killed"] is not None, "no worker process was found to kill"
    assert sorted(killed["result"]) == sorted(result)
    for name, values in result.items():
        assert killed["result"][name] == pytest.approx(values, rel=1e-9, abs=1e-12), name


def _children(pid: int) -> list[int]:
    out = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid:
            out.append(int(stat.parent.name))
    return out


def _kill_a_worker_of(data, folder) -> dict:
    """Candidate fits on a pool of two worker processes, one of them SIGKILLed 1 s in."""
    code = CHILD.format(tests=os.path.dirname(__file__), data=str(data), folder=str(folder))
    code = code.replace("workers=1", "workers=2")
    process = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    killed, deadline = None, time.monotonic() + 120
    while killed is None and process.poll() is None and time.monotonic() < deadline:
        # the pool's workers are the children of the forkserver, the child's own child
        workers = [w for server in _children(process.pid) for w in _children(server)]
        if workers:
            time.sleep(1.0)  # well into the first fits
            os.kill(workers[0], signal.SIGKILL)
            killed = workers[0]
        time.sleep(0.05)
    out, _ = process.communicate(timeout=600)
    assert process.returncode == 0, out
    return {"killed": killed, "result": finished(out)}


def test_candidate_fits_on_a_dask_cluster_equal_the_local_ones(data):
    """``diagnose --scheduler``: the fits run on the cluster's workers and give the same fit
    (the fit is deterministic: BOBYQA from the same start on the same simulations)."""
    from distributed import LocalCluster

    from scooter_drake.diagnosis.attribution import NoiseFloor, rank_candidates
    from scooter_drake.evaluation.prepared import prepare_run
    from scooter_drake.runs import read_dataset

    signals = ["ax_deck_mps2", "omega_front_radps", "omega_rear_radps"]
    runs = [
        prepare_run(r, signals, body_cutoff_hz=None, onset_from_metadata=True)
        for r in read_dataset(data)
    ]
    kwargs = dict(
        candidates=["road_friction"], signals=signals, noise=NoiseFloor.from_runs(runs, signals),
        max_evaluations=4, refine=False, progress=False,
    )  # fmt: skip
    _, base_scores, local = rank_candidates(short(), runs, workers=1, **kwargs)
    # road friction changes the launch and the braking: fitted on the record through the
    # braking, and compared with the base model scored on the same samples (a likelihood
    # ratio needs the same data)
    fit = local["road_friction"]
    assert (fit.record, fit.through_braking) == (True, True)
    assert base_scores[(True, True)][0].n == fit.fit.n
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=True) as cluster:
        _, _, remote = rank_candidates(short(), runs, scheduler=cluster.scheduler_address, **kwargs)
    assert remote["road_friction"].x.tolist() == local["road_friction"].x.tolist()
    assert remote["road_friction"].fit.j == local["road_friction"].fit.j
