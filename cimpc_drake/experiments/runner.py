"""Running an experiment's jobs on Dask's distributed scheduler.

Local by default (a ``LocalCluster`` of single-threaded worker processes, one per
core), or any running cluster by address. Each finished job is appended to
``DIR/jobs.jsonl`` at once, so a rerun with the same folder skips finished jobs
and a crash or Ctrl-C loses only the jobs in flight.
"""

from __future__ import annotations

import json
import logging
import os
import socket
import sys
import threading
import time
import uuid
from dataclasses import asdict
from pathlib import Path
from urllib.parse import urlparse

from .definitions import Experiment, Options, get_experiment
from .jobs import Job, run_job

__all__ = ["ExperimentError", "run_experiment", "load_records", "check_out_dir", "connect"]

MANIFEST = "experiment.json"
RECORDS = "jobs.jsonl"
CONNECT_TIMEOUT_S = 5.0  # s: the TCP check (4 s) plus the handshake stay within 10 s


class ExperimentError(RuntimeError):
    """A user-facing failure (unreachable scheduler, a folder of another experiment)."""


def load_records(out: Path) -> dict[str, dict]:
    """key -> last record of ``out/jobs.jsonl`` (a torn last line from a crash is ignored)."""
    path = Path(out) / RECORDS
    records: dict[str, dict] = {}
    if not path.is_file():
        return records
    with open(path) as fh:
        for line in fh:
            line = line.strip()
            if not line:
                continue
            try:
                rec = json.loads(line)
            except json.JSONDecodeError:
                continue
            if isinstance(rec, dict) and "key" in rec:
                records[rec["key"]] = rec
    return records


def _identity(exp: Experiment, opts: Options) -> dict:
    """What must match for a folder's results to be resumed (samples may grow or shrink)."""
    ident = {"experiment": exp.name, "scale": opts.scale, "duration": exp.duration(opts), "seed": opts.seed}
    if opts.controller != "cimpc":  # a baseline's results never mix with CI-MPC's (issue 17)
        ident["controller"] = opts.controller
    return ident


def check_out_dir(out: Path, exp: Experiment, opts: Options) -> None:
    """ValueError when ``out`` holds another experiment's results (or other files)."""
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise ValueError(f"--out {out} exists and is not a folder")
    manifest = out / MANIFEST
    if manifest.is_file():
        try:
            old = json.loads(manifest.read_text())
        except json.JSONDecodeError as exc:
            raise ValueError(f"--out {out}: unreadable {MANIFEST} ({exc})") from None
        want = _identity(exp, opts)
        if old.get("experiment") != exp.name:
            raise ValueError(f"--out {out} holds results of experiment {old.get('experiment')!r}, not {exp.name!r}; "
                             "choose another folder")
        diff = {k: (old.get("identity", {}).get(k), v) for k, v in want.items() if old.get("identity", {}).get(k) != v}
        if diff:
            shown = ", ".join(f"{k} {a!r} there vs {b!r} now" for k, (a, b) in diff.items())
            raise ValueError(f"--out {out} holds {exp.name} results made with other settings ({shown}); "
                             "choose another folder")
        others = sorted({r.get("job", {}).get("experiment") for r in load_records(out).values()} - {exp.name, None})
        if others:
            raise ValueError(f"--out {out}: {RECORDS} holds jobs of experiment(s) {', '.join(others)}, not "
                             f"{exp.name}; choose another folder")
    elif out.is_dir() and any(out.iterdir()):
        raise ValueError(f"--out {out} is not empty and holds no experiment results ({MANIFEST} missing)")


def _write_manifest(out: Path, exp: Experiment, opts: Options) -> None:
    data = {"experiment": exp.name, "identity": _identity(exp, opts), "options": asdict(opts),
            "samples": exp.samples(opts), "updated": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())}
    (out / MANIFEST).write_text(json.dumps(data, indent=2) + "\n")


def _check_reachable(address: str, timeout: float) -> None:
    """A TCP connection to the scheduler within ``timeout`` s, else ExperimentError."""
    url = urlparse(address if "://" in address else f"tcp://{address}")
    if url.scheme == "inproc":  # a cluster in this process (tests, notebooks)
        return
    try:
        port = url.port
    except ValueError:  # e.g. a port above 65535
        port = None
    if url.scheme not in ("tcp", "tls") or not url.hostname or not port:
        raise ValueError(f"--scheduler must look like tcp://HOST:PORT (PORT 1-65535), got {address!r}")
    try:
        with socket.create_connection((url.hostname, url.port), timeout=timeout):
            pass
    except OSError as exc:
        raise ExperimentError(f"cannot reach the Dask scheduler at {address}: {exc}") from None


def _client_within(address: str, seconds: float):
    """A Client of ``address``, or ExperimentError after ``seconds`` (Dask's own connect timeout
    does not cover a port that accepts connections but never answers the handshake)."""
    from dask.distributed import Client

    box: dict = {}

    def target():
        try:
            box["client"] = Client(address, timeout=f"{seconds}s")
        except BaseException as exc:  # noqa: BLE001 - reported below
            box["error"] = exc

    th = threading.Thread(target=target, daemon=True, name="cimpc-connect")
    th.start()
    th.join(seconds + 0.5)
    if th.is_alive():
        raise ExperimentError(f"cannot connect to the Dask scheduler at {address}: no Dask handshake within "
                              f"{seconds:g} s (is it a Dask scheduler?)")
    if "error" in box:
        err = box["error"]
        if isinstance(err, (OSError, TimeoutError)):
            raise ExperimentError(f"cannot connect to the Dask scheduler at {address}: {err}")
        # e.g. an HTTP server or proxy there: Dask reads its bytes as a frame length (MemoryError)
        raise ExperimentError(f"cannot connect to the Dask scheduler at {address}: it did not answer as a Dask "
                              f"scheduler ({type(err).__name__}: {str(err)[:120]})")
    return box["client"]


def connect(scheduler: str | None, workers: int | None):
    """(client, cluster): a Client of the scheduler at ``scheduler``, or of a new LocalCluster
    with ``workers`` single-threaded worker processes (None: one per core)."""
    from dask.distributed import Client, LocalCluster

    if scheduler:
        _check_reachable(scheduler, 4.0)
        return _client_within(scheduler, CONNECT_TIMEOUT_S), None
    n = workers or os.cpu_count() or 1
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # inherited by the worker processes
    cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address="127.0.0.1:0",
                           silence_logs=logging.CRITICAL)
    return Client(cluster), cluster


def _failed(job: Job, error: str) -> dict:
    return {"key": job.key, "job": job.to_dict(), "perturbation": job.perturbation, "status": "failed",
            "error": error}


def run_experiment(name: str, out, *, options: Options | None = None, scheduler: str | None = None,
                   workers: int | None = None, timeout: float | None = None, progress: bool = True,
                   retry_failed: bool = False, report: bool = True) -> dict:
    """Run (or resume) experiment ``name`` into folder ``out``; return the report's results dict.

    Args:
        options: :class:`~cimpc_drake.experiments.definitions.Options` (samples, scale, duration, seed, plants).
        scheduler: ``tcp://HOST:PORT`` of a running Dask scheduler (None: a LocalCluster).
        workers: LocalCluster worker processes (None: one per core); ignored with ``scheduler``.
        timeout: wall-time limit (s) per job (None: 60 s + 40 x the simulated duration).
        progress: a tqdm bar (done, failed, running, queued) on stderr when it is a terminal.
        retry_failed: also rerun jobs recorded as failed.
    Raises:
        ValueError: unknown name, bad options, a folder of another experiment.
        ExperimentError: the scheduler cannot be reached.
    """
    exp = get_experiment(name)
    opts = Options() if options is None else options
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1):
        raise ValueError(f"workers must be a positive integer, got {workers!r}")
    if timeout is not None and not (timeout > 0):
        raise ValueError(f"timeout must be positive, got {timeout!r}")
    per_job_timeout = timeout  # None: from each job's duration
    out = Path(out)
    check_out_dir(out, exp, opts)
    out.mkdir(parents=True, exist_ok=True)
    _write_manifest(out, exp, opts)
    records = load_records(out)
    if retry_failed:
        records = {k: r for k, r in records.items() if r.get("status") == "done"}

    def todo(planned):
        return [j for j in planned if j.key not in records and j.key not in submitted]

    submitted: dict[str, Job] = {}
    planned = exp.plan(opts, records)
    pending_jobs = todo(planned)
    wall = None
    if pending_jobs:
        wall = _run_jobs(exp, opts, out, records, submitted, pending_jobs, todo, scheduler, workers,
                         per_job_timeout, progress)
    planned = exp.plan(opts, records)
    if wall is None and (out / "results.json").is_file():  # nothing ran: keep the last run's timing
        try:
            wall = json.loads((out / "results.json").read_text()).get("last_run")
        except json.JSONDecodeError:
            wall = None
    if report:
        from .report import write_report

        return write_report(exp, opts, [records[j.key] for j in planned if j.key in records], out,
                            wall_time_s=wall)
    return {"records": len(records)}


def _run_jobs(exp, opts, out, records, submitted, first, todo, scheduler, workers, timeout, progress) -> dict:
    """Submit ``first`` (and, for adaptive experiments, what the plan adds); return
    {"jobs_s": wall time from the first submission to the last result, "jobs", "threads"}."""
    from dask.distributed import as_completed
    from tqdm import tqdm

    client, cluster = connect(scheduler, workers)
    threads = sum(client.nthreads().values()) or 1
    futures = {}
    on_terminal = getattr(sys.stderr, "isatty", lambda: False)()
    bar = tqdm(total=len(first), desc=exp.name, unit="job", disable=not (progress and on_terminal),
               dynamic_ncols=True, file=sys.stderr)
    done = failed = 0
    run_id = uuid.uuid4().hex[:8]

    def submit(jobs):
        for job in jobs:
            submitted[job.key] = job
            limit = timeout or 60.0 + 40.0 * job.duration
            fut = client.submit(run_job, job.to_dict(), limit, key=f"cimpc-{exp.name}-{job.key}-{run_id}",
                                pure=False, retries=0)
            futures[fut.key] = (fut, job)
            ac.add(fut)

    def postfix():
        inflight = len(futures)
        bar.set_postfix_str(f"done={done} failed={failed} running={min(inflight, threads)}"
                            f" queued={max(0, inflight - threads)}")

    ac = as_completed()
    t0 = time.perf_counter()
    try:
        submit(first)
        postfix()
        with open(out / RECORDS, "a") as fh:
            for fut in ac:
                _, job = futures.pop(fut.key)
                try:
                    rec = fut.result()
                except Exception as exc:  # noqa: BLE001 - e.g. the worker process died
                    rec = _failed(job, f"{type(exc).__name__}: {exc}")
                rec["finished"] = time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())
                records[job.key] = rec
                fh.write(json.dumps(rec) + "\n")
                fh.flush()
                os.fsync(fh.fileno())
                if rec.get("status") == "done":
                    done += 1
                else:
                    failed += 1
                bar.update(1)
                if exp.adaptive:  # the next steps of the chains
                    more = todo(exp.plan(opts, records))
                    if more:
                        bar.total += len(more)
                        submit(more)
                postfix()
                bar.refresh()
        return {"jobs_s": time.perf_counter() - t0, "jobs": done + failed, "threads": threads}
    except KeyboardInterrupt:
        for fut, _ in list(futures.values()):
            fut.cancel()
        raise
    finally:
        bar.close()
        client.close()
        if cluster is not None:
            cluster.close()
