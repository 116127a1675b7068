"""ehafdi-bench: the performance figures of architecture.md §5, measured in one run, as JSON."""

from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np

from ehafdi_sim import model
from ehafdi_sim.parameters import EhaParameters, faulted_gains
from ehafdi_sim.step_test import STEP_M, WINDOW_S, Actuator, simulate_step_tests


def _best_of(repeats: int, run) -> float:
    """Shortest wall time of several runs: the least disturbed by the rest of the machine."""
    best = float("inf")
    for _ in range(repeats):
        start = time.perf_counter()
        run()
        best = min(best, time.perf_counter() - start)
    return best


def bench_simulation(batch_size: int = 2000, real_time_s: float = 2.0) -> dict:
    params = EhaParameters()
    simulate_step_tests(0.0, 0.0)   # compile (or load the cache) outside the timing

    # One actuator in 10 ms blocks, as the simulator node runs it.
    actuator = Actuator()
    block = np.full(100, STEP_M)
    blocks = int(real_time_s / 0.01)
    elapsed = _best_of(3, lambda: [actuator.advance(block) for _ in range(blocks)])
    real_time_factor = real_time_s / elapsed

    rng = np.random.default_rng(0)
    clogging, gain_loss = rng.uniform(0, 0.25, batch_size), rng.uniform(0, 0.25, batch_size)
    elapsed = _best_of(2, lambda: simulate_step_tests(clogging, gain_loss, noise_jack_m=1e-5,
                                                       noise_spool_m=1e-6, seed=np.arange(batch_size)))
    responses_per_s = batch_size / elapsed

    # Baseline: the same kernel source run by CPython on numpy scalars, one step at a time.
    baseline_samples = 200   # 20 ms of one response; cost per step is flat, so it extrapolates
    state = model.initial_state(1)
    gains = [np.atleast_1d(g).astype(float) for g in faulted_gains(params, 0.0, 0.0)]
    outputs = [np.empty((1, baseline_samples)) for _ in range(3)]
    command = np.full((1, baseline_samples), STEP_M)
    empty = np.zeros((1, 0))
    steps = model.steps_per_sample(params, 10_000.0)
    elapsed = _best_of(1, lambda: model._integrate.py_func(state, *gains, model._constants(params), command,
                                                           empty, empty, steps, *outputs))
    baseline_step_s = elapsed / (baseline_samples * steps)
    steps_per_response = int(round(WINDOW_S / params.time_step_s))
    baseline_responses_per_s = 1.0 / (baseline_step_s * steps_per_response)
    return {
        "one_actuator_real_time_factor": round(real_time_factor, 1),
        "one_actuator_target_real_time_factor": 50,
        "batch_step_responses_per_s": round(responses_per_s, 1),
        "batch_target_step_responses_per_s": 500,
        "batch_size": batch_size,
        "baseline_interpreted_step_responses_per_s": round(baseline_responses_per_s, 3),
        "batch_speedup_vs_baseline": round(responses_per_s / baseline_responses_per_s, 0),
        "one_actuator_speedup_vs_baseline": round(real_time_factor * baseline_responses_per_s * WINDOW_S, 0),
    }


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="ehafdi-bench", description=__doc__)
    parser.add_argument("--batch-size", type=int, default=2000)
    parser.add_argument("--only", choices=("simulation",), action="append",
                        help="run only these sections (default: all)")
    args = parser.parse_args(argv)
    sections = args.only or ["simulation"]
    report = {}
    if "simulation" in sections:
        report["simulation"] = bench_simulation(args.batch_size)
    json.dump(report, sys.stdout, indent=2)
    print()
    return 0


if __name__ == "__main__":
    sys.exit(main())
