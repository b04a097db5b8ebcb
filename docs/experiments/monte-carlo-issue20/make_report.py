"""Write the Monte Carlo report (report.md, overlay figures, results.json) of a results folder
from the records it holds, also of a run stopped before all its jobs finished.

usage: python make_report.py OUT_DIR ROBOT SCALE   (e.g. x1-quadruped quadruped 1)"""
import sys
from pathlib import Path

from cimpc_drake.experiments.definitions import EXPERIMENTS, Options
from cimpc_drake.experiments.report import write_report
from cimpc_drake.experiments.runner import load_records


def main(out, robot, scale):
    exp = EXPERIMENTS["monte-carlo"]
    opts = Options(samples=100, scale=float(scale), robots=(robot,))
    records = load_records(Path(out))
    planned = exp.plan(opts, records)
    done = [records[j.key] for j in planned if j.key in records]
    res = write_report(exp, opts, done, out)
    print(out, len(done), "of", len(planned), "jobs;", res["table"] if "table" in res else "")


if __name__ == "__main__":
    main(*sys.argv[1:4])
