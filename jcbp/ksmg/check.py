"""`jcbp run --check`: the conflict diagnosis (jcbp.task.diagnose) of every task of a task file on its
scene, before any motion: configurations sampled within the joint limits, at times over the task's
duration (up to its Stop Condition), findings named by the constraints' file:line. The samples of one
time (SAMPLES / TIMES = 8) are the starts of the reachability search at that time."""

from __future__ import annotations

import numpy as np

from .. import task
from .pipeline import PipelineError, stop_time

SAMPLES = 32
TIMES = 4  # sample times over [0, stop time]


def check_tasks(loaded, tasks, samples: int = SAMPLES, seed: int = 0) -> dict:
    """{task name: task.Diagnosis} of the tasks' own levels (the pipeline's guard level left out)."""
    cfg = loaded.run
    out = {}
    for tk in tasks:
        try:
            t_end = stop_time(tk, float(cfg["cycle"]), float(cfg["max_duration"]))
        except PipelineError:  # the condition never holds: diagnose at t = 0
            t_end = 0.0
        times = np.linspace(0.0, t_end, TIMES) if t_end > 0 else (0.0,)
        out[tk.name] = task.diagnose(
            loaded.system, tk.levels, times=times, samples=samples, seed=seed, sources=tk.sources
        )
    return out
