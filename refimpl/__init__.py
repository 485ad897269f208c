"""ostlab.refimpl: the deterministic reference simulator and baselines, driven by ``ostlab.spec``."""

from .engine import Engine, RunOptions, RunResult, run_scenario

__all__ = ["Engine", "RunOptions", "RunResult", "run_scenario"]
