"""The paper's simulation experiments (§V-A) as job lists run on Dask's distributed scheduler.

``cimpc experiment NAME``; :func:`run_experiment` from Python. Rooms: jobs (one
simulation in a worker), perturb (Fig. 7 starts), definitions (the experiments),
runner (Dask), report (tables, figures).
"""

from .definitions import EXPERIMENTS, Experiment, Options, get_experiment
from .jobs import Job, run_job
from .runner import ExperimentError, run_experiment

__all__ = ["EXPERIMENTS", "Experiment", "ExperimentError", "Job", "Options", "get_experiment", "run_experiment",
           "run_job"]
