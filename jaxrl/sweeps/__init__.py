"""Hyperparameter sweeps: configs x seeds in one compiled, sharded program."""

from jaxrl.sweeps.space import Choice, LogUniform, Uniform, expand
from jaxrl.sweeps.plan import Plan, make_plan
from jaxrl.sweeps.sweep import SweepResult, select_devices, sweep
from jaxrl.sweeps.saved import evaluate_run, load_best

__all__ = ["Choice", "LogUniform", "Plan", "SweepResult", "Uniform", "evaluate_run", "expand", "load_best",
           "make_plan", "select_devices", "sweep"]
