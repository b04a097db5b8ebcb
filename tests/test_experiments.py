"""cimpc_drake.experiments: the Dask runner, the experiments' jobs, bad input (issue 16).

Short: simulated durations of a fraction of a second; one in-process LocalCluster
shared by the module, and one scheduler + worker started as separate processes.
"""

from __future__ import annotations

import json
import os
import shutil
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("dask.distributed")

from cimpc_drake.experiments import EXPERIMENTS, Experiment, ExperimentError, Job, Options, run_experiment, run_job
from cimpc_drake.experiment_command import main as experiment_main
from cimpc_drake.experiments.definitions import push_chain
from cimpc_drake.experiments.runner import check_out_dir, load_records


@pytest.fixture(scope="module")
def cluster():
    """An in-process LocalCluster: one worker thread in this process."""
    from dask.distributed import LocalCluster

    c = LocalCluster(n_workers=1, threads_per_worker=1, processes=False, dashboard_address="127.0.0.1:0")
    yield c
    c.close()


def _lines(folder: Path) -> list[dict]:
    return [json.loads(l) for l in (folder / "jobs.jsonl").read_text().splitlines() if l.strip()]


def test_two_job_monte_carlo_on_in_process_cluster(cluster, tmp_path):
    out = tmp_path / "mc"
    opts = Options(samples=1, duration=0.3, plants=("lcp",))
    res = run_experiment("monte-carlo", out, options=opts, scheduler=cluster.scheduler_address, progress=False)
    assert res["jobs"] == 2 and res["jobs_failed"] == 0
    recs = _lines(out)
    assert sorted(r["key"] for r in recs) == ["hopper-lcp-0000", "quadruped-lcp-0000"]
    for r in recs:
        assert r["status"] == "done"
        assert r["summary"]["sim_time_s"] == pytest.approx(0.3)
        assert r["perturbation"]["kind"] == "initial" and len(r["perturbation"]["q0"]) in (4, 11)
        q = np.asarray(r["trajectory"]["q"])
        assert np.allclose(q[0], r["perturbation"]["q0"], atol=1e-3)  # the run started at the drawn state
    for f in ("report.md", "results.json", "monte_carlo_hopper.png", "monte_carlo_quadruped.png"):
        assert (out / f).is_file(), f
    assert "| hopper |" in (out / "report.md").read_text()
    # a rerun with the same folder skips the finished jobs: it never even connects to a scheduler
    again = run_experiment("monte-carlo", out, options=opts, scheduler="tcp://127.0.0.1:1", progress=False)
    assert again["jobs"] == 2 and len(_lines(out)) == 2 and again["last_run"] == res["last_run"]


def test_failed_jobs_recorded_without_stopping_others(cluster, tmp_path, monkeypatch):
    good = Job("good", "two", "hopper-in-place", "lcp", 0, 0.2, {"kind": "none"}, group="g")
    bad = Job("bad", "two", "hopper-in-place", "lcp", 0, 0.2, {"kind": "bogus"}, group="g")
    slow = Job("slow", "two", "quadruped-forward", "lcp", 0, 120.0, {"kind": "none"}, group="g")  # minutes of work
    exp = Experiment("two", "test", lambda o, r: [bad, good, slow], 1, 0.2, "unused")
    monkeypatch.setitem(EXPERIMENTS, "two", exp)
    res = run_experiment("two", tmp_path / "two", scheduler=cluster.scheduler_address, progress=False, timeout=10.0)
    by = {r["key"]: r for r in _lines(tmp_path / "two")}
    assert by["good"]["status"] == "done" and by["good"]["summary"]["sim_time_s"] == pytest.approx(0.2)
    assert by["bad"]["status"] == "failed" and "bogus" in by["bad"]["error"]
    assert by["slow"]["status"] == "failed" and by["slow"]["error"].startswith("timeout")
    assert by["slow"]["elapsed_s"] < 60  # stopped near its 10 s limit, not after the whole run
    assert res["jobs_failed"] == 2 and {f["key"] for f in res["failures"]} == {"bad", "slow"}


def test_real_scheduler_and_worker_processes(tmp_path):
    """`dask scheduler` and `dask worker` started as a user would, on 127.0.0.1 only."""
    dask_cli = Path(sys.executable).with_name("dask")
    if not dask_cli.exists():
        dask_cli = shutil.which("dask")
    if not dask_cli:
        pytest.skip("the dask command line is not installed")
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1")
    sfile = tmp_path / "scheduler.json"
    procs = [subprocess.Popen([str(dask_cli), "scheduler", "--host", "127.0.0.1", "--port", "0",
                               "--no-dashboard", "--scheduler-file", str(sfile)], env=env,
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)]
    try:
        deadline = time.time() + 60
        while not sfile.is_file() and time.time() < deadline:
            time.sleep(0.2)
        address = json.loads(sfile.read_text())["address"]
        assert address.startswith("tcp://127.0.0.1:")
        procs.append(subprocess.Popen([str(dask_cli), "worker", address, "--nthreads", "1", "--nworkers", "1",
                                       "--host", "127.0.0.1", "--no-dashboard"], env=env,
                                      stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        out = tmp_path / "mc"
        code = _cli(["monte-carlo", "--samples", "1", "--duration", "0.2", "--plants", "drake", "--out", str(out),
                     "--scheduler", address, "--no-progress"])
        assert code == 0
        recs = _lines(out)
        assert len(recs) == 2 and all(r["status"] == "done" for r in recs)
        assert all(r["pid"] != os.getpid() for r in recs)  # ran in the worker process
        assert (out / "report.md").is_file()
    finally:
        for p in reversed(procs):
            p.terminate()
        for p in procs:
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                p.kill()


def _cli(argv):
    from cimpc_drake.cli import main

    return main(["experiment", *argv])


# ----------------------------------------------------------------------------- bad input
def test_unknown_experiment(capsys):
    assert _cli(["no-such-thing", "--out", "/nonexistent/x"]) == 2
    assert "unknown experiment 'no-such-thing'" in capsys.readouterr().err
    with pytest.raises(ValueError, match="unknown experiment"):
        run_experiment("no-such-thing", "/nonexistent/x")


@pytest.mark.parametrize("n", ["0", "-3", "two"])
def test_non_positive_samples(n, capsys):
    with pytest.raises(SystemExit) as e:
        _cli(["monte-carlo", "--samples", n])
    assert e.value.code == 2 and "--samples" in capsys.readouterr().err
    with pytest.raises(ValueError, match="samples"):
        Options(samples=0)


def test_unreachable_scheduler_fails_fast(tmp_path, capsys):
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()  # nothing listens there now
    t0 = time.perf_counter()
    with pytest.raises(ExperimentError, match="cannot reach the Dask scheduler"):
        run_experiment("payload", tmp_path / "p", scheduler=f"tcp://127.0.0.1:{port}", progress=False)
    assert _cli(["payload", "--out", str(tmp_path / "q"), "--scheduler", f"tcp://127.0.0.1:{port}"]) == 2
    assert "cannot reach" in capsys.readouterr().err
    assert time.perf_counter() - t0 < 20  # two attempts, each well within 10 s
    with pytest.raises(ValueError, match="tcp://HOST:PORT"):
        run_experiment("payload", tmp_path / "r", scheduler="tcp://127.0.0.1", progress=False)


def test_silent_scheduler_port_fails_within_10_s(tmp_path):
    """A port that accepts connections but never speaks Dask: a clear error, no hang."""
    srv = socket.socket()
    srv.bind(("127.0.0.1", 0))
    srv.listen(8)
    try:
        t0 = time.perf_counter()
        with pytest.raises(ExperimentError, match="cannot connect to the Dask scheduler"):
            run_experiment("payload", tmp_path / "p", scheduler=f"tcp://127.0.0.1:{srv.getsockname()[1]}",
                           progress=False)
        assert time.perf_counter() - t0 < 10
    finally:
        srv.close()


def test_out_folder_of_another_experiment(tmp_path):
    from cimpc_drake.experiments.runner import _write_manifest

    out = tmp_path / "res"
    out.mkdir()
    _write_manifest(out, EXPERIMENTS["payload"], Options())
    with pytest.raises(ValueError, match="holds results of experiment 'payload'"):
        check_out_dir(out, EXPERIMENTS["incline"], Options())
    with pytest.raises(ValueError, match="other settings"):
        check_out_dir(out, EXPERIMENTS["payload"], Options(scale=1.5))
    check_out_dir(out, EXPERIMENTS["payload"], Options())  # the same experiment resumes
    other = tmp_path / "other"
    other.mkdir()
    (other / "notes.txt").write_text("x")
    with pytest.raises(ValueError, match="not empty"):
        check_out_dir(other, EXPERIMENTS["payload"], Options())


def test_torn_last_line_is_ignored(tmp_path):
    (tmp_path / "jobs.jsonl").write_text(json.dumps({"key": "a", "status": "done"}) + "\n{\"key\": \"b\", \"sta")
    assert list(load_records(tmp_path)) == ["a"]


# ----------------------------------------------------------------------------- jobs and perturbations
def test_push_bisection_chain():
    vals, lo, hi = push_chain(1.0, 6, [])
    assert vals == [1.0] and lo == 0.0 and hi is None
    vals, lo, hi = push_chain(1.0, 6, [True, True, False])  # 1 ok, 2 ok, 4 fails -> bisect 3
    assert vals[:4] == [1.0, 2.0, 4.0, 3.0] and (lo, hi) == (2.0, 4.0)
    vals, lo, hi = push_chain(1.0, 6, [False, True])  # 1 fails -> 0.5 ok -> 0.75
    assert vals[:3] == [1.0, 0.5, 0.75] and (lo, hi) == (0.5, 1.0)
    vals, *_ = push_chain(1.0, 3, [True, True, True])
    assert len(vals) == 3


def test_quadruped_start_feet_on_ground():
    from cimpc_drake.contact.model import PlantContactModel
    from cimpc_drake.experiments.perturb import quadruped_start
    from cimpc_drake.experiments.compat import load_reference
    from cimpc_drake.robots import get_robot

    ref = load_reference("quadruped_gait")
    model = PlantContactModel.from_spec(get_robot("quadruped"))
    rng = np.random.default_rng(3)
    for _ in range(5):
        q, v, off = quadruped_start(ref, model, rng)
        gaps = model.contact_positions(q)[:, 2] - 0.001
        assert np.allclose(gaps, off["drop"], atol=1e-9)  # all four feet at the drop height
        assert 0.0 <= off["drop"] <= 0.1 and not v.any()
        assert all(0.6 <= off[k] <= 0.8 for k in ("thigh_a", "calf_a", "thigh_b"))
        assert q[2] - ref.q[1][2] == pytest.approx(off["base_pitch"]) and 0 <= off["base_pitch"] <= 0.05
        thigh = q[3::2] + q[2]  # absolute thigh angles of legs 1-4 (rear 1, 2; front 3, 4)
        np.testing.assert_allclose(thigh, [off["thigh_a"], off["thigh_b"]] * 2, atol=1e-12)  # paired 1-3, 2-4
        calf = thigh + q[4::2]
        if off["height_from"] == "A":  # one A leg keeps the drawn lower-leg angle and sets the height
            assert np.isclose(calf[[0, 2]], -off["calf_a"], atol=1e-9).any()


def test_hopper_start_ranges_scale():
    from cimpc_drake.experiments.perturb import hopper_start
    from cimpc_drake.experiments.compat import load_reference

    ref = load_reference("hopper_in_place")
    rng = np.random.default_rng(0)
    offs = np.array([list(hopper_start(ref, rng, 1.5)[2].values()) for _ in range(300)])
    assert offs[:, 0].min() < -0.5 and offs[:, 0].max() > 0.5 and np.abs(offs[:, 0]).max() <= 0.75
    assert offs[:, 3].max() <= 0 and offs[:, 3].min() >= -0.45
    with pytest.raises(ValueError, match="scale"):
        hopper_start(ref, rng, 0.0)


def test_payload_spec_adds_mass():
    from cimpc_drake.contact.plant import make_plant
    from cimpc_drake.experiments.jobs import payload_spec
    from cimpc_drake.robots import get_robot

    def total(spec):
        plant = make_plant(spec)
        ctx = plant.CreateDefaultContext()
        return sum(plant.get_body(b).get_mass(ctx) for b in plant.GetBodyIndices(plant.GetModelInstanceByName(spec.name)))

    assert total(payload_spec("quadruped", 3.0)) == pytest.approx(total(get_robot("quadruped")) + 3.0)


def test_run_job_never_raises():
    rec = run_job(Job("x", "e", "no-such-scenario", "lcp", 0, 0.1).to_dict())
    assert rec["status"] == "failed" and "no-such-scenario" in rec["error"]
    rec = run_job({"key": "y", "bad": 1})
    assert rec["status"] == "failed"


@pytest.mark.parametrize("scenario", ["quadruped-forward", "biped-walk"])
@pytest.mark.parametrize("terrain", ["sinusoid", "steps"])
def test_terrain_hooks_start_above_the_unmodelled_ground(scenario, terrain):
    from cimpc_drake.contact.model import PlantContactModel
    from cimpc_drake.experiments.jobs import SCENARIO_ROBOT, scenario_hooks
    from cimpc_drake.robots import get_robot

    job = Job("k", "terrains", scenario, "lcp", 0, 1.0, {"kind": "terrain", "terrain": terrain, "amplitude": 0.04})
    hooks = scenario_hooks(job)
    spec = get_robot(SCENARIO_ROBOT[scenario])
    ground = hooks["plant_terrain"]().surface("ground")
    p = PlantContactModel.from_spec(spec).contact_positions(hooks["q0"])
    gaps = p[:, 2] - 0.001 - ground.height(p[:, 0])
    assert gaps.min() >= -1e-9  # no foot starts inside the ground
    assert hooks["_record"]["terrain_x0"] == pytest.approx(p[:, 0].max() + 0.2, abs=1e-3)
    assert hooks["config"].impact_threshold is not None  # the contact-height heuristic is on
    assert ground.height(np.array([hooks["_record"]["terrain_x0"] + 0.2])).item() != 0.0  # the terrain is there


def test_touchdowns_ignore_contact_chatter():
    from types import SimpleNamespace

    from cimpc_drake.experiments.jobs import touchdowns
    from cimpc_drake.robots import get_robot

    t = np.arange(0, 2.0, 0.005)
    f = np.zeros((len(t), 3))
    for start in (0.2, 1.0):  # two stance phases, the first chattering for 20 ms at its start
        f[(t >= start) & (t < start + 0.3), 0] = 50.0
    f[(t >= 0.205) & (t < 0.215), 0] = 0.0
    res = SimpleNamespace(t=t, forces=f)
    spec = get_robot("hopper")
    assert touchdowns(res, spec) == 2
    assert touchdowns(res, spec, until=0.9) == 1
    assert touchdowns(res, spec, min_air=0.0) == 3


def test_end_progress_tolerance():
    """Monte Carlo recovery's forward-progress check (issue 20): within max(20 % of the
    reference's, 0.02 m) of the reference's progress over the last window."""
    from cimpc_drake.experiments.jobs import end_progress

    t = np.linspace(0.0, 2.0, 201)
    ref = np.zeros((201, 2))
    ref[:, 0] = 0.2 * t  # 0.2 m/s: 0.2 m over the last second, tolerance 0.04 m
    q = ref.copy()
    q[:, 0] = 0.23 * t - 0.3  # offset, 15 % faster: within
    pr = end_progress(t, q, ref, 1.0)
    assert pr["ok"] and pr["reference_progress_m"] == pytest.approx(0.2) and pr["tolerance_m"] == pytest.approx(0.04)
    q[:, 0] = 0.25 * t  # 25 % faster: outside
    assert not end_progress(t, q, ref, 1.0)["ok"]
    ref[:, 0] = 0.0  # in place: 0.02 m
    q[:, 0] = 0.5 + 0.015 * t
    assert end_progress(t, q, ref, 1.0)["ok"]
    q[:, 0] = 0.5 - 0.03 * t  # still drifting back: 0.03 m > 0.02 m
    assert not end_progress(t, q, ref, 1.0)["ok"]


def test_hopper_start_clipped_onto_joint_limits():
    """At 1.5x the drawn leg extension can pass the leg's 0.1 m stop: the start is clipped onto
    it and the recorded offset is the one applied."""
    from cimpc_drake.contact.model import PlantContactModel
    from cimpc_drake.experiments.compat import load_reference
    from cimpc_drake.experiments.perturb import hopper_start
    from cimpc_drake.robots import get_robot

    ref = load_reference("hopper_in_place")
    plant = PlantContactModel.from_spec(get_robot("hopper")).plant
    limits = (plant.GetPositionLowerLimits(), plant.GetPositionUpperLimits())
    rng = np.random.default_rng(1)
    legs = []
    for _ in range(60):
        q, _, off = hopper_start(ref, rng, 1.5, limits)
        assert limits[0][3] <= q[3] <= limits[1][3]
        assert q[3] == pytest.approx(ref.q[1][3] + off["leg_extension"])
        legs.append(q[3])
    assert min(legs) == pytest.approx(limits[0][3])  # some draws were clipped
    jobs = EXPERIMENTS["monte-carlo"].plan(Options(samples=30, scale=1.5, plants=("lcp",)), {})
    hop = [np.asarray(j.perturbation["q0"]) for j in jobs if j.key.startswith("hopper")]
    assert min(q[3] for q in hop) >= limits[0][3]


def test_monte_carlo_quadruped_plans_with_joint_limits():
    """The Monte Carlo's own controller settings (MC_CONFIG) reach the scenario: the quadruped's
    planner knows the plant's joint stops and sees at most 5 cm of x error, the hopper's leg
    force is weighted 0.01; --robots runs one robot."""
    from cimpc_drake.experiments.jobs import scenario_hooks

    jobs = EXPERIMENTS["monte-carlo"].plan(Options(samples=1, plants=("drake",)), {})
    hooks = {j.key.split("-")[0]: scenario_hooks(j) for j in jobs}
    assert hooks["quadruped"]["config"].joint_limits is True
    assert hooks["quadruped"]["config"].track_error_max[0] == 0.05
    assert np.isinf(hooks["quadruped"]["config"].track_error_max[1:]).all()
    assert hooks["hopper"]["config"].u_weights == [1e-3, 1e-2]
    only = EXPERIMENTS["monte-carlo"].plan(Options(samples=2, robots=("quadruped",)), {})
    assert len(only) == 4 and all(j.key.startswith("quadruped") for j in only)
    with pytest.raises(ValueError, match="--robots biped"):  # not a robot of the Monte Carlo
        EXPERIMENTS["monte-carlo"].plan(Options(samples=2, robots=("biped",)), {})
