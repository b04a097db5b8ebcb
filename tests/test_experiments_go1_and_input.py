"""Issue 16: the Go1 in the ``pushes`` experiment, the bisection's stop, ``--robots``, and the
bad input of ``cimpc experiment`` (scheduler addresses, --out folders, --duration, samples).

The Go1 jobs run on the point-foot LcpSimulator for under a second of simulated time.
"""

from __future__ import annotations

import importlib.util
import json
import socket
import threading
import time
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("dask.distributed")

from cimpc_drake.experiments import EXPERIMENTS, ExperimentError, Job, Options, run_experiment, run_job
from cimpc_drake.experiments.definitions import PUSH_RESOLUTION, push_chain, push_chains
from cimpc_drake.experiments.runner import check_out_dir

REPO = Path(__file__).resolve().parents[1]


def _cli(argv):
    from cimpc_drake.cli import main

    return main(["experiment", *argv])


# ----------------------------------------------------------------------------- bisection
def test_push_chain_stops_at_the_resolution():
    # 4 ok, 8 fails: bisect 6 (ok), 7 (fails), 6.5 (ok): bracket 0.5 <= 0.1 x 7 -> stop
    vals, lo, hi = push_chain(4.0, 20, [True, False, True, False, True], resolution=0.1)
    assert vals == [4.0, 8.0, 6.0, 7.0, 6.5] and (lo, hi) == (6.5, 7.0)
    vals, lo, hi = push_chain(4.0, 20, [True, False, True, False], resolution=0.1)
    assert len(vals) == 5  # bracket (6, 7) is 14 % wide: one more step
    # doublings: 8 by default, then the chain ends without a failure
    vals, lo, hi = push_chain(1.0, 20, [True] * 9)
    assert vals == [2.0 ** k for k in range(9)] and lo == 256.0 and hi is None
    # no expansions (benchmarks/go1_push.py): the first impulse is the upper end
    assert push_chain(12.0, 5, [True], expansions=0) == ([12.0], 12.0, None)
    assert push_chain(12.0, 5, [False, True], expansions=0)[0] == [12.0, 6.0, 9.0]


def test_pushes_plan_has_the_go1_chains_and_robots_selects():
    chains = push_chains()
    go1 = {k: v for k, v in chains.items() if k.startswith("go1-")}
    assert set(go1) == {"go1-trot-lateral", "go1-trot-forward", "go1-stand-lateral", "go1-stand-forward"}
    plan = EXPERIMENTS["pushes"].plan
    jobs = plan(Options(robots=("go1",), plants=("lcp", "drake")), {})
    assert len(jobs) == 8 and {j.scenario for j in jobs} == {"go1-trot", "go1-stand"}
    j = next(j for j in jobs if j.key == "go1-trot-forward-drake-step0")
    assert j.perturbation["direction"] == "forward" and j.duration == pytest.approx(3.2)  # push at 1.2 s + 2 s
    # the next step follows the recorded outcome: survived -> twice the impulse
    rec = {j.key: {"status": "done", "outcome": {"ok": True}}}
    nxt = [k for k in plan(Options(robots=("go1-trot-forward",), plants=("drake",)), rec)]
    assert [k.key for k in nxt] == ["go1-trot-forward-drake-step0", "go1-trot-forward-drake-step1"]
    assert nxt[1].perturbation["impulse"] == pytest.approx(2 * j.perturbation["impulse"])
    assert {k.key.split("-")[0] for k in plan(Options(robots=("hopper", "biped")), {})} == {"hopper", "biped"}
    assert len(EXPERIMENTS["terrains"].plan(Options(robots=("biped",), plants=("lcp",)), {})) == 5
    with pytest.raises(ValueError, match="--robots go2"):
        plan(Options(robots=("go2",)), {})
    with pytest.raises(ValueError, match="robots"):
        Options(robots="hopper")
    with pytest.raises(ValueError, match="--duration 1 s ends before the push"):
        plan(Options(duration=1.0, robots=("go1",)), {})
    assert plan(Options(duration=1.0, robots=("pushbot",)), {})  # its push at 0.4 s is inside
    # a folder whose chain was made with another first impulse is not resumed
    other = {"hopper-lcp-step0": {"status": "done", "outcome": {"ok": True}, "perturbation": {"impulse": 99.0}}}
    with pytest.raises(ValueError, match="other push settings"):
        plan(Options(robots=("hopper",), plants=("lcp",)), other)


# ----------------------------------------------------------------------------- Go1 jobs
def _go1_job(impulse: float, duration: float) -> dict:
    return Job(f"go1-trot-lateral-lcp-{impulse:g}", "pushes", "go1-trot", "lcp", 0, duration,
               {"kind": "push", "direction": "lateral", "time": 0.3, "impulse": impulse, "step": 0},
               group="go1-trot-lateral/lcp").to_dict()


def test_go1_push_jobs_survive_a_small_push_and_fall_under_a_large_one():
    small = run_job(_go1_job(1.5, 0.6), timeout=300)
    assert small["status"] == "done", small.get("error")
    o = small["outcome"]
    assert o["ok"] and o["fell_at_s"] is None and o["checks"]["min_body_height_m"] > 0.2
    assert small["summary"]["policy"]["period_ms"] == pytest.approx(10.0)  # 100 Hz, as cimpc run reports
    q = np.asarray(small["trajectory"]["q"])
    assert q[:, 1].max() - q[0, 1] > 0.005  # the push moved the trunk sideways (+y; 9 mm when measured)
    big = run_job(_go1_job(40.0, 0.8), timeout=300)
    assert big["status"] == "done", big.get("error")
    assert not big["outcome"]["ok"] and big["outcome"]["reason"].startswith("fell")
    assert 0.3 < big["outcome"]["fell_at_s"] <= 0.8
    # FallMonitor ended the run at the fall (within one 0.05 s check period)
    assert big["summary"]["interrupted"] and big["summary"]["sim_time_s"] < 0.8
    assert big["outcome"]["stopped_at_fall_s"] == pytest.approx(big["outcome"]["fell_at_s"], abs=0.06)


def test_build_go1_push_bad_input():
    from cimpc_drake.diagrams.go1_push import build_go1_push

    with pytest.raises(ValueError, match="scenario"):
        build_go1_push(scenario="go1-step")
    with pytest.raises(ValueError, match="direction"):
        build_go1_push(direction="up")
    with pytest.raises(ValueError, match="direction"):
        build_go1_push(direction=(0.0, 0.0, 1.0))
    with pytest.raises(ValueError, match="impulse"):
        build_go1_push(impulse=-1.0)
    with pytest.raises(ValueError, match="push_time"):
        build_go1_push(push_time=0.0)


def test_go1_push_benchmark_bisects_with_the_shared_chain(monkeypatch):
    spec = importlib.util.spec_from_file_location("go1_push_bench", REPO / "benchmarks" / "go1_push.py")
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    tried = []

    def fake(setting, direction, impulse, push_time):
        tried.append(impulse)
        return impulse <= 7.3, "" if impulse <= 7.3 else "fell"

    monkeypatch.setattr(bench, "trial", fake)
    r = bench.bisect({"estimator": "off"}, "lateral", 12.0, 4, 1.2)
    assert tried == [12.0, 6.0, 9.0, 7.5, 6.75]
    assert (r["survived_Ns"], r["failed_Ns"]) == (6.75, 7.5) and len(r["trials"]) == 5


# ----------------------------------------------------------------------------- bad input
def test_scheduler_port_out_of_range(tmp_path):
    with pytest.raises(ValueError, match="tcp://HOST:PORT"):
        run_experiment("payload", tmp_path / "p", scheduler="tcp://127.0.0.1:99999", progress=False)


def test_scheduler_address_of_a_non_dask_server_fails_clearly(tmp_path):
    """An HTTP server (or a proxy) at the address: 'did not answer as a Dask scheduler', fast."""
    srv = socket.socket()
    srv.bind(("127.0.0.1", 0))
    srv.listen(8)

    def serve():
        while True:
            try:
                conn, _ = srv.accept()
            except OSError:
                return
            conn.sendall(b"HTTP/1.1 400 Bad Request\r\nContent-Length: 0\r\n\r\n" * 4)

    threading.Thread(target=serve, daemon=True).start()
    try:
        t0 = time.perf_counter()
        with pytest.raises(ExperimentError, match="did not answer as a Dask scheduler"):
            run_experiment("payload", tmp_path / "p", scheduler=f"tcp://127.0.0.1:{srv.getsockname()[1]}",
                           progress=False)
        assert time.perf_counter() - t0 < 10
    finally:
        srv.close()


def test_unreachable_scheduler_each_attempt_within_10_s(tmp_path, capsys):
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    t0 = time.perf_counter()
    assert _cli(["incline", "--out", str(tmp_path / "q"), "--scheduler", f"tcp://127.0.0.1:{port}"]) == 2
    assert time.perf_counter() - t0 < 10
    assert "cannot reach the Dask scheduler" in capsys.readouterr().err


def test_out_folder_whose_jobs_are_another_experiments(tmp_path):
    from cimpc_drake.experiments.runner import _write_manifest

    out = tmp_path / "res"
    out.mkdir()
    _write_manifest(out, EXPERIMENTS["incline"], Options())
    rec = {"key": "k", "job": {"experiment": "payload"}, "status": "done"}
    (out / "jobs.jsonl").write_text(json.dumps(rec) + "\n")
    with pytest.raises(ValueError, match="holds jobs of experiment"):
        check_out_dir(out, EXPERIMENTS["incline"], Options())


@pytest.mark.parametrize("argv, field", [(["--samples", "0"], "--samples"), (["--workers", "0"], "--workers"),
                                          (["--timeout", "-1"], "--timeout"), (["--duration", "0"], "--duration"),
                                          (["--scale", "0"], "--scale")])
def test_non_positive_counts_on_the_command_line(argv, field, capsys):
    with pytest.raises(SystemExit) as e:
        _cli(["payload", *argv])
    assert e.value.code == 2 and field in capsys.readouterr().err


def test_unknown_robot_and_non_positive_samples_at_the_api(tmp_path, capsys):
    assert _cli(["pushes", "--robots", "go2", "--out", str(tmp_path / "x"), "--no-progress"]) == 2
    assert "--robots go2" in capsys.readouterr().err
    for bad in (0, -1, 2.5, True):
        with pytest.raises(ValueError, match="samples"):
            Options(samples=bad)
    with pytest.raises(ValueError, match="workers"):
        run_experiment("payload", tmp_path / "w", workers=0)
    with pytest.raises(ValueError, match="timeout"):
        run_experiment("payload", tmp_path / "t", timeout=0)


def test_scaling_benchmark_runs_both_worker_counts(tmp_path):
    spec = importlib.util.spec_from_file_location("scaling_bench", REPO / "benchmarks" / "experiment_scaling.py")
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    path = tmp_path / "scaling.json"
    assert bench.main(["--json", str(path), "--samples", "1", "--duration", "0.2", "--keep", str(tmp_path / "k")]) == 0
    d = json.loads(path.read_text())
    assert set(d["runs"]) == {"1", "2"} and all(r["jobs"] == 1 and r["failed"] == 0 for r in d["runs"].values())
    assert d["runs"]["2"]["same_outcomes"] and d["speedup_jobs_wall"] > 0
    assert (tmp_path / "k" / "monte-carlo-2-workers" / "report.md").is_file()
