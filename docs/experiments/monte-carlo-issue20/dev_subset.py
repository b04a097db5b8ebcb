"""Issue 20 development runs: the Monte Carlo's own jobs for a subset of starts (one robot, one plant),
optionally with CiMpcConfig overrides (--over JSON), in a small process pool; prints one line per job."""
import json, os, sys, time, argparse
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
from concurrent.futures import ProcessPoolExecutor

def one(args):
    jd, over = args
    from cimpc_drake.experiments.jobs import run_job
    jd = dict(jd); p = dict(jd["perturbation"])
    if over is not None:
        cfg = dict(p.get("config") or {}); cfg.update(over); p["config"] = cfg
    jd["perturbation"] = p
    r = run_job(jd, timeout=900)
    o = r.get("outcome", {})
    return (jd["key"], r["status"], o.get("ok"), o.get("reason") or r.get("error"), r["elapsed_s"],
            (o.get("end_tracking") or {}).get("q_rms_without_x"), o.get("fell_at_s"))

if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("--robot", default="quadruped"); ap.add_argument("--plant", default="lcp")
    ap.add_argument("--samples", default="0-19"); ap.add_argument("--scale", type=float, default=1.0)
    ap.add_argument("--over", default="null"); ap.add_argument("--duration", type=float, default=6.0)
    ap.add_argument("--workers", type=int, default=2); ap.add_argument("--tag", default="")
    a = ap.parse_args()
    from cimpc_drake.experiments.definitions import EXPERIMENTS, Options
    idx = []
    for part in a.samples.split(","):
        lo, _, hi = part.partition("-"); idx += list(range(int(lo), int(hi or lo) + 1))
    n = max(idx) + 1
    jobs = EXPERIMENTS["monte-carlo"].plan(Options(samples=n, scale=a.scale, duration=a.duration, plants=(a.plant,)), {})
    jobs = [j for j in jobs if j.key.startswith(a.robot) and int(j.key[-4:]) in idx]
    over = json.loads(a.over)
    t0 = time.time(); ok = 0
    with ProcessPoolExecutor(a.workers) as ex:
        for res in ex.map(one, [(j.to_dict(), over) for j in jobs]):
            ok += bool(res[2]); print(a.tag, *res, flush=True)
    print(a.tag, f"RESULT {ok}/{len(jobs)} {a.robot} {a.plant} x{a.scale} over={a.over} wall {time.time()-t0:.0f}s", flush=True)
