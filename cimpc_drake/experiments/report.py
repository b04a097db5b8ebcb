"""An experiment's report: ``DIR/report.md`` (tables, figures, failures), ``DIR/*.png``, ``DIR/results.json``.

Measured numbers only; the paper's figures stand in their own column for comparison.
"""

from __future__ import annotations

import json
import time
from collections import defaultdict
from dataclasses import asdict
from pathlib import Path

import numpy as np

from .definitions import PUSH_RESOLUTION, Experiment, Options, chain_robot, push_chain, push_chains

__all__ = ["write_report", "tables", "CRITERIA"]

#: how each experiment judges a run (stated in the report)
CRITERIA = {
    "monte-carlo": "Recovered: no fall (the robot's fall limits: base height, |pitch - reference's| at the same time), the configuration "
                   "without the forward position within an rms of the reference over the last gait period (hopper "
                   "0.05 over 0.92 s, quadruped 0.03 over 0.94 s), and the forward progress over that period within "
                   "max(20 % of the reference's, 0.02 m) of the reference's (quadruped 0.185 +- 0.037 m, hopper in "
                   "place 0 +- 0.02 m). Both plants start from the same drawn states.",
    "terrains": "The planner plans on flat ground (contact-height heuristic, eq. 38, on); the simulated plant has "
                "the terrain. Touchdowns: foot contacts (> 1 N, after at least 50 ms off the ground) made before the fall or the end of the run. "
                "Success: no fall and at least half the reference's forward progress.",
    "payload": "The payload is a point mass at the torso's centre of mass in the simulated plant only; success is "
               "the quadruped-forward scenario's own criterion (no fall, progress within 20 %, q rms <= 0.03).",
    "incline": "The simulated ground rises at the incline from x = 0.3 m (planner: flat ground, contact-height "
               "heuristic on). Walked: no fall (base height above the ground under it) and at least half the "
               "reference's forward progress over the run.",
    "pushes": "One push (a generalised impulse landing in one simulator step) per run; survived: no fall over the "
              "run (pushbot: |theta| <= 1.2 rad and back within 0.05 rad at the end); the planar robots need not "
              "return to their reference (the in-place hopper pushed hard flies off upright, lands and hops on "
              "metres away). The Go1: one horizontal push "
              "at the body's centre of mass spread over 0.1 s (drake plant; the lcp plant: in one step) at 1.2 s, "
              "run to 3.2 s; survived: issue 13's criteria (no fall, the trot resumed within 2 s, every foot "
              "within 0.15 m of its reference position at the end; the drake plant with the estimator on). The "
              "first impulse doubles while survived (8 times at most), then bisection between the largest "
              "survived and the smallest failed until the bracket is within 10 % of the smallest failed impulse "
              "(or the steps run out: 'not converged').",
}


def _duration_text(exp, opts, records) -> str:
    if exp.duration(opts) is not None:
        return f"{exp.duration(opts):g} s"
    ds = sorted({r["job"]["duration"] for r in records})
    return ", ".join(f"{d:g}" for d in ds) + " s (per robot: 100 hops or steps)"


def _fmt(v, digits=3):
    if v is None:
        return "-"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        return f"{v:.{digits}g}"
    return str(v)


def _by(records, *fields):
    out = defaultdict(list)
    for r in records:
        job = r["job"]
        out[tuple(job.get(f) if f != "robot" else job["group"].split("/")[0] for f in fields)].append(r)
    return out


def _ok(r) -> bool:
    return r.get("status") == "done" and bool(r["outcome"]["ok"])


def _mc_ok(r) -> bool:
    """A Monte Carlo run recovered: the job's verdict and the end-progress check (recomputed from
    the stored trajectory for records made before the check was part of the verdict)."""
    if not _ok(r):
        return False
    pr = r["outcome"].get("end_progress")
    if pr is None:
        from .jobs import end_progress

        window = r["outcome"]["end_tracking"]["window_s"]
        pr = end_progress(r["trajectory"]["t"], r["trajectory"]["q"], r["reference"], window)
    return bool(pr["ok"])


def _mc_table(records, plants, exp):
    rows = []
    g = _by(records, "robot", "plant")
    for robot in ("hopper", "quadruped"):
        row = {"robot": robot}
        for p in plants:
            rs = g.get((robot, p), [])
            done = [r for r in rs if r.get("status") == "done"]
            rec = sum(_mc_ok(r) for r in done)
            qr = [r["outcome"]["end_tracking"]["q_rms_without_x"] for r in done if _mc_ok(r)]
            falls = [r["outcome"]["fell_at_s"] for r in done if r["outcome"]["fell_at_s"] is not None]
            row[f"{p}: recovered"] = f"{rec} / {len(rs)}"
            row[f"{p}: job failures"] = len(rs) - len(done)
            row[f"{p}: end q_rms w/o x median (recovered)"] = float(np.median(qr)) if qr else None
            row[f"{p}: falls (median time s)"] = f"{len(falls)} ({np.median(falls):.2f})" if falls else "0"
            row[f"{p}: wall s per job (median)"] = float(np.median([r["summary"]["wall_time_s"] for r in done])) if done else None
        row["paper (Fig. 7)"] = exp.paper.get(robot, "")
        rows.append(row)
    return rows


def _run_cell(r) -> str:
    if r is None:
        return "-"
    if r.get("status") != "done":
        return "job failed"
    o = r["outcome"]
    fell = o.get("fell_at_s")
    td = o.get("touchdowns")
    if td is not None and td >= 100:
        td = "100+"
    if fell is None:
        return f"{td} touchdowns, no fall" + ("" if o["ok"] else f" ({o['reason']})")
    return f"{td} touchdowns, fell at {fell:.2f} s"


def _terrain_table(records, plants, exp):
    rows = []
    g = _by(records, "group", "plant")
    for group in dict.fromkeys(r["job"]["group"] for r in records):
        robot, terrain = group.split("/")
        row = {"robot": robot, "terrain": terrain}
        for p in plants:
            rs = g.get((group, p), [])
            row[p] = _run_cell(rs[0] if rs else None)
        row["paper"] = exp.paper.get(robot, "")
        rows.append(row)
    return rows


def _payload_table(records, plants, exp):
    rows = []
    g = _by(records, "group", "plant")
    for group in dict.fromkeys(r["job"]["group"] for r in records):
        row = {"payload": group}
        for p in plants:
            rs = g.get((group, p), [])
            r = rs[0] if rs else None
            if r is None or r.get("status") != "done":
                row[f"{p}: success"] = "job failed" if r else "-"
                continue
            row[f"{p}: success"] = _fmt(r["outcome"]["ok"]) + ("" if r["outcome"]["ok"] else f" ({r['outcome']['reason']})")
            row[f"{p}: q_rms"] = r["summary"]["tracking"]["q_rms"]
            row[f"{p}: progress m (ref)"] = (f"{r['summary']['tracking']['x_progress_m']:.3f} "
                                            f"({r['summary']['tracking']['reference_x_progress_m']:.3f})")
        row["paper (Fig. 5)"] = exp.paper["quadruped"] if group.startswith("3 ") else ""
        rows.append(row)
    return rows


def _incline_table(records, plants, exp):
    rows = []
    g = _by(records, "group", "plant")
    groups = sorted(dict.fromkeys(r["job"]["group"] for r in records), key=lambda s: float(s.split()[0]))
    largest = {p: None for p in plants}
    broken = {p: False for p in plants}
    for group in groups:
        row = {"incline": group}
        for p in plants:
            rs = g.get((group, p), [])
            r = rs[0] if rs else None
            row[p] = _run_cell(r)
            if r is not None and r.get("status") == "done":
                row[p] += f", {r['outcome']['progress_m']:.2f} m"
            if not broken[p] and r is not None and _ok(r):
                largest[p] = float(group.split()[0])
            else:
                broken[p] = True
        rows.append(row)
    rows.append({"incline": "largest walked (all smaller ones too)",
                 **{p: "none" if largest[p] is None else f"{largest[p]:g} deg" for p in plants}})
    rows[-1]["paper (Table III)"] = exp.paper["biped"]
    return rows


def _pushes_table(records, plants, exp, opts: Options):
    rows = []
    g = _by(records, "robot", "plant")
    for robot, (scenario, coord, t_push, first) in push_chains(opts.robots).items():
        go1 = scenario.startswith("go1-")
        m = _robot_mass("go1" if go1 else robot)
        row = {"robot": robot, "pushed": f"{coord} at {t_push:g} s" + (" (N s at the body CoM over 0.1 s)" if go1 else "")
               + ("" if m is None or robot == "pushbot" else f"; {m:.3g} kg: 1 N s = {1 / m:.2g} m/s")}
        for p in plants:
            rs = sorted(g.get((robot, p), []), key=lambda r: r["perturbation"]["step"])
            outcomes = []
            for r in rs:
                if r.get("status") != "done":
                    break
                outcomes.append(_ok(r))
            values, lo, hi = push_chain(first * opts.scale, exp.samples(opts), outcomes, resolution=PUSH_RESOLUTION)
            fails = sum(r.get("status") != "done" for r in rs)
            pending = len(outcomes) < len(values) and not fails
            if hi is not None:
                cell = f"survived {lo:.3g}, failed at {hi:.3g} (bracket {100 * (hi - lo) / hi:.0f} %)"
            else:
                cell = f"survived {lo:.3g} (no failure found)"
            if rs and not fails and hi is not None and hi - lo > PUSH_RESOLUTION * hi:
                cell += " not converged" + (" (still running)" if pending else "")
            why = [r["outcome"]["reason"] for r in rs if r.get("status") == "done" and not _ok(r)
                   and hi is not None and abs(r["perturbation"]["impulse"] - hi) < 1e-9]
            if go1 and why:  # why the smallest failed push failed
                cell += f"; at {hi:.3g}: {why[0].replace('; the run was ended at the fall', '')}"
            row[p] = cell + f" [{len(outcomes)} steps" + (f", {fails} job failed]" if fails else "]")
        row["paper"] = exp.paper.get(chain_robot(robot), "")
        rows.append(row)
    if not any(c[0].startswith("go1-") for c in push_chains(None).values()):
        rows.append({"robot": "go1", "pushed": "-", **{p: "not run: no Go1 scenario in this build" for p in plants},
                     "paper": exp.paper.get("go1", "")})
    return rows


def _robot_mass(robot: str) -> float | None:
    """Total mass (kg) of a robot's model (the Go1: the point-foot model's body and feet)."""
    try:
        if robot == "go1":
            from cimpc_drake.robots.go1_point_foot import go1_params

            d = go1_params()
            return float(d.params.body_mass + 4 * d.params.foot_mass)
        from cimpc_drake.contact.model import PlantContactModel
        from cimpc_drake.robots import get_robot

        plant = PlantContactModel.from_spec(get_robot(robot)).plant
        return float(plant.CalcTotalMass(plant.CreateDefaultContext()))
    except Exception:  # noqa: BLE001 - the mass is a comment in the table, not a result
        return None


def tables(exp: Experiment, opts: Options, records: list[dict]) -> list[dict]:
    """The rows of the experiment's results table (one dict per row, columns in order)."""
    plants = list(opts.plants)
    if exp.name == "monte-carlo":
        return _mc_table(records, plants, exp)
    if exp.name == "terrains":
        return _terrain_table(records, plants, exp)
    if exp.name == "payload":
        return _payload_table(records, plants, exp)
    if exp.name == "incline":
        return _incline_table(records, plants, exp)
    if exp.name == "pushes":
        return _pushes_table(records, plants, exp, opts)
    return [{"job": r["key"], "status": r.get("status"), "ok": _ok(r),
             "reason": r.get("error") or r.get("outcome", {}).get("reason", "")} for r in records]


def _markdown(rows: list[dict]) -> str:
    if not rows:
        return "(no finished jobs)\n"
    cols = list(dict.fromkeys(k for r in rows for k in r))
    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    for r in rows:
        lines.append("| " + " | ".join(_fmt(r.get(c)).replace("|", "\\|") for c in cols) + " |")
    return "\n".join(lines) + "\n"


# ----------------------------------------------------------------------------- figures
def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _mc_figures(records, opts, out: Path) -> list[str]:
    """Fig. 7: every sample's base height and pitch overlaid (recovered blue, not red), reference dashed."""
    plt = _plt()
    names = []
    for robot in ("hopper", "quadruped"):
        rs = [r for r in records if r["job"]["group"].split("/")[0] == robot and r.get("status") == "done"]
        if not rs:
            continue
        fig, ax = plt.subplots(2, len(opts.plants), figsize=(5 * len(opts.plants), 6), squeeze=False, sharex=True)
        for c, plant in enumerate(opts.plants):
            sub = [r for r in rs if r["job"]["plant"] == plant]
            for r in sorted(sub, key=_mc_ok):  # recovered runs drawn last, on top
                t = np.asarray(r["trajectory"]["t"])
                q = np.asarray(r["trajectory"]["q"])
                fell = r["outcome"].get("fell_at_s")
                keep = t <= (fell + 0.3 if fell is not None else np.inf)  # a fallen run: until the fall
                col = "tab:blue" if _mc_ok(r) else "tab:red"
                ax[0, c].plot(t[keep], q[keep, 1], color=col, lw=0.6, alpha=0.6)
                ax[1, c].plot(t[keep], q[keep, 2], color=col, lw=0.6, alpha=0.6)
            if sub:
                t = np.asarray(sub[0]["trajectory"]["t"])
                ref = np.asarray(sub[0]["reference"])
                ax[0, c].plot(t, ref[:, 1], "k--", lw=1.0, label="reference")
                ax[1, c].plot(t, ref[:, 2], "k--", lw=1.0)
                ax[0, c].set_ylim(min(0.0, ref[:, 1].min() - 0.2), ref[:, 1].max() + 0.5)
                ax[1, c].set_ylim(-0.8, 0.8)
            n_ok = sum(_mc_ok(r) for r in sub)
            ax[0, c].set_title(f"{robot}, {plant} plant: {n_ok} / {len(sub)} recovered")
            ax[0, c].set_ylabel("base height (m)")
            ax[1, c].set_ylabel("pitch (rad)")
            ax[1, c].set_xlabel("time (s)")
            ax[0, c].legend(fontsize=7)
        fig.suptitle(f"Monte Carlo ({len(rs)} runs, scale {opts.scale:g}): perturbed starts overlaid")
        fig.tight_layout()
        name = f"monte_carlo_{robot}.png"
        fig.savefig(out / name, dpi=100)
        plt.close(fig)
        names.append(name)
    return names


def _bar_figure(records, opts, out: Path, name: str, value, ylabel: str, title: str) -> list[str]:
    plt = _plt()
    groups = list(dict.fromkeys(r["job"]["group"] for r in records))
    if not groups:
        return []
    fig, ax = plt.subplots(figsize=(max(6, 0.6 * len(groups) * len(opts.plants)), 4))
    w = 0.8 / len(opts.plants)
    for k, plant in enumerate(opts.plants):
        ys, colors = [], []
        for gname in groups:
            r = next((r for r in records if r["job"]["group"] == gname and r["job"]["plant"] == plant), None)
            ys.append(value(r) if r is not None and r.get("status") == "done" else np.nan)
            colors.append("tab:green" if r is not None and _ok(r) else "tab:red")
        ax.bar(np.arange(len(groups)) + k * w, ys, w, color=colors, edgecolor="k", alpha=0.5 + 0.4 * k,
               label=f"{plant} plant")
    ax.set_xticks(np.arange(len(groups)) + 0.4 - w / 2, groups, rotation=45, ha="right", fontsize=8)
    ax.set_ylabel(ylabel)
    ax.set_title(title + " (green: success, red: failure; left bar lcp, right drake)")
    fig.tight_layout()
    fig.savefig(out / name, dpi=100)
    plt.close(fig)
    return [name]


def _pushes_figure(records, opts, out: Path) -> list[str]:
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7, 4))
    robots = list(push_chains(opts.robots))
    fig.set_size_inches(max(7, 1.3 * len(robots)), 4)
    for i, robot in enumerate(robots):
        for k, plant in enumerate(opts.plants):
            for r in records:
                if r["job"]["group"] != f"{robot}/{plant}" or r.get("status") != "done":
                    continue
                ok = _ok(r)
                ax.plot(i + 0.15 * (2 * k - 1), r["perturbation"]["impulse"], "o" if ok else "x",
                        color="tab:green" if ok else "tab:red", ms=7)
    ax.set_xticks(range(len(robots)), [f"{r}\n(lcp | drake)".replace("-", "\n", 1) if r.startswith("go1-")
                                       else f"{r}\n(lcp | drake)" for r in robots], fontsize=8)
    ax.set_ylabel("push impulse (N s; pushbot N m s)")
    ax.set_yscale("log")
    ax.set_title("Bisection of the largest push (o survived, x failed)")
    fig.tight_layout()
    fig.savefig(out / "pushes.png", dpi=100)
    plt.close(fig)
    return ["pushes.png"]


def _figures(exp, opts, records, out: Path) -> list[str]:
    if exp.name == "monte-carlo":
        return _mc_figures(records, opts, out)
    if exp.name == "terrains":
        return _bar_figure(records, opts, out, "terrains.png", lambda r: r["outcome"]["survived_s"],
                           "time survived (s)", "Terrains")
    if exp.name == "payload":
        return _bar_figure(records, opts, out, "payload.png", lambda r: r["summary"]["tracking"]["q_rms"],
                           "q rms (rad, m)", "Payload")
    if exp.name == "incline":
        return _bar_figure(records, opts, out, "incline.png", lambda r: r["outcome"]["survived_s"],
                           "time walked before the fall (s)", "Incline")
    if exp.name == "pushes":
        return _pushes_figure(records, opts, out)
    return []


# ----------------------------------------------------------------------------- report
def write_report(exp: Experiment, opts: Options, records: list[dict], out, *, wall_time_s=None) -> dict:
    """Write report.md, the figures and results.json into ``out``; return the results dict."""
    out = Path(out)
    rows = tables(exp, opts, records)
    figs = _figures(exp, opts, records, out)
    failures = [{"key": r["key"], "error": r.get("error", "")} for r in records if r.get("status") != "done"]
    slim = [{k: v for k, v in r.items() if k not in ("trajectory", "reference")} for r in records]
    results = {
        "experiment": exp.name, "description": exp.description, "options": asdict(opts),
        "samples": exp.samples(opts), "samples_meaning": exp.samples_meaning,
        "duration_s": exp.duration(opts), "jobs": len(records), "jobs_failed": len(failures),
        "last_run": wall_time_s, "table": rows, "failures": failures, "figures": figs, "paper": exp.paper,
        "written": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()), "records": slim,
    }
    (out / "results.json").write_text(json.dumps(results, indent=1) + "\n")
    md = [f"# Experiment `{exp.name}`", "", exp.description + ".", "",
          f"- jobs: {len(records)} finished ({len(failures)} failed); "
          + (f"{exp.samples_meaning}: {exp.samples(opts)}; " if exp.samples_meaning != "unused" else "") +
          f"simulated duration per job: {_duration_text(exp, opts, records)}; scale: {opts.scale:g}; seed: {opts.seed}; "
          f"plants: {', '.join(opts.plants)}"]
    if getattr(opts, "controller", "cimpc") != "cimpc":  # a baseline ran the jobs (issue 17)
        md.append(f"- controller: {opts.controller} (in place of CI-MPC; the criteria below are the same)")
    if wall_time_s:
        md.append(f"- last run: {wall_time_s['jobs']} jobs in {wall_time_s['jobs_s']:.1f} s wall on "
                  f"{wall_time_s['threads']} worker thread(s)")
    md += ["", "## Results", "", _markdown(rows)]
    if exp.name in CRITERIA:
        md += [CRITERIA[exp.name], ""]
    stopped = sum(1 for r in records if (r.get("outcome") or {}).get("stopped_at_fall_s") is not None)
    if stopped:
        md += [f"{stopped} run(s) were ended at the fall (checked every 0.05 s of simulated time; the verdict "
               "cannot change after it): their progress and touchdowns count up to the fall.", ""]
    for f in figs:
        md += [f"![{f}]({f})", ""]
    md += ["## Failed jobs", ""]
    md += [f"- `{f['key']}`: {f['error']}" for f in failures] or ["none"]
    (out / "report.md").write_text("\n".join(md) + "\n")
    return results
