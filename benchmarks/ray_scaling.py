"""ES generation throughput: Ray actors vs local worker processes, and Ray's bytes per generation.

Every configuration trains its own ``ESAlgo`` from the same seed. Backends agree bit-for-bit,
so every configuration plays exactly the same generations (same episodes, same env steps):
the comparison is of the backends alone. Configurations are interleaved (repeat 1 of each, then
repeat 2 of each, ...), so noise from other work on the machine hits all of them alike; each
repeat times ``--generations`` generations (after ``--warmup`` untimed ones) and the table shows
the median over repeats of env steps per second (evaluation + update, as ``learn`` runs them).

Usage::

    pip install -e '.[ray]'
    python benchmarks/ray_scaling.py [--population 64] [--generations 5] [--repeats 5]
    python benchmarks/ray_scaling.py --address auto   # on a running cluster (ray start ...)

The Ray backend keeps optimiser replicas on its actors (seeds and fitness travel, parameters do
not). Bytes per generation are the pickled payloads the Ray driver ships and receives (see
``RayBackend.comm``); the one-off strategy-state broadcast is reported separately.
"""

from __future__ import annotations

import argparse
import os
import statistics
import time
from typing import Any

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback

from es_bench import ESAlgo


class _Timer(BaseCallback):
    """Stops ``learn`` after ``n`` generations; records each generation's end time and steps."""

    es_bench_per_generation = True  # once per generation, after the update

    def __init__(self, n: int) -> None:
        super().__init__()
        self.n = n
        self.marks: list[tuple[float, int]] = []

    def _on_training_start(self) -> None:
        self.marks = [(time.perf_counter(), self.model.num_timesteps)]

    def _on_step(self) -> bool:
        self.marks.append((time.perf_counter(), self.model.num_timesteps))
        return len(self.marks) <= self.n


def run_generations(model: ESAlgo, n: int) -> tuple[float, int]:
    """Run ``n`` generations; return (seconds, env steps)."""
    timer = _Timer(n)
    model.learn(2**62, callback=timer, reset_num_timesteps=False, log_interval=None)
    (t0, s0), (t1, s1) = timer.marks[0], timer.marks[-1]
    return t1 - t0, s1 - s0


def _comm_row(label: str, model: ESAlgo) -> None:
    comm: Any = model._backend.comm
    per = comm.per_generation()
    print(
        f"| {label} | {per['to_workers']:,.0f} | {per['from_workers']:,.0f} | {per['total']:,.0f} | "
        f"{comm.sync_bytes:,} | {model.es.num_params * np.dtype(np.float32).itemsize:,} | "
        f"{comm.syncs} | {comm.reruns} |"
    )


def _make(args: argparse.Namespace, backend: str, workers: int, options: dict[str, Any]) -> ESAlgo:
    """A model with its backend started and ``--warmup`` generations run."""
    model = ESAlgo(
        "MlpPolicy", args.env, population_size=args.population, seed=args.seed,
        backend=backend, n_workers=workers, backend_kwargs=options,
    )
    model.learn(0)  # builds the backend; reset_num_timesteps=False from here
    run_generations(model, args.warmup)  # starts the workers, builds their lanes
    return model


def main() -> None:
    """Measure every configuration and print a markdown table plus the communication volume."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env", default="FlappyBird-v0")
    parser.add_argument("--population", type=int, default=64)
    parser.add_argument("--generations", type=int, default=5)
    parser.add_argument("--warmup", type=int, default=2)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    parser.add_argument("--address", default=None, help="Ray cluster address (default: a new local instance)")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()

    import ray

    # (label, backend, workers, backend_kwargs); every configuration plays the same run.
    configs = [(f"processes x{w}", "processes", w, {}) for w in args.workers]
    configs += [(f"ray x{w}", "ray", w, {}) for w in args.workers]
    if args.address is None:
        # Logical CPUs: one per actor of every Ray configuration (they are all alive, but only one
        # configuration runs at a time).
        cpus = sum(w for _, backend, w, _ in configs if backend == "ray")
        ray.init(address="local", num_cpus=cpus, include_dashboard=False, logging_level="warning")
    else:
        ray.init(address=args.address, logging_level="warning")
    models: dict[str, ESAlgo] = {}
    results: dict[str, list[tuple[float, int]]] = {c[0]: [] for c in configs}
    try:
        for label, backend, workers, options in configs:
            models[label] = _make(args, backend, workers, options)
        for _ in range(args.repeats):  # interleaved
            for label, *_ in configs:
                results[label].append(run_generations(models[label], args.generations))
        steps = [s for _, s in results[configs[0][0]]]
        assert all([s for _, s in results[c]] == steps for c in results), "backends disagree"
        assert len({m.es.fingerprint() for m in models.values()}) == 1, "backends disagree"
        fps = {c: [s / t for t, s in results[c]] for c in results}
        ms = {c: [1000 * t / args.generations for t, _ in results[c]] for c in results}
        load = os.getloadavg()[0]
        base = statistics.median(fps[configs[0][0]])
        print(
            f"{args.env}, population {args.population}, {args.repeats} repeats x {args.generations} "
            f"generations (median env steps per generation "
            f"{statistics.median(steps) / args.generations:,.0f}); {os.cpu_count()} logical cores, "
            f"1-min load average {load:.1f} at the end; Ray {ray.__version__}\n"
        )
        print(f"| configuration | env steps/s (median) | min - max | ms / generation | vs {configs[0][0]} |")
        print("|---|---:|---:|---:|---:|")
        for label in results:
            med = statistics.median(fps[label])
            print(
                f"| {label} | {med:,.0f} | {min(fps[label]):,.0f} - {max(fps[label]):,.0f} | "
                f"{statistics.median(ms[label]):.1f} | {med / base:.2f}x |"
            )
        print()
        print("| Ray configuration | bytes to workers / gen | bytes from workers / gen | total / gen | "
              "one-off state broadcast | parameter vector (float32) | full-state syncs | re-runs |")
        print("|---|---:|---:|---:|---:|---:|---:|---:|")
        for label, backend, *_ in configs:
            if backend == "ray":
                _comm_row(label, models[label])
    finally:
        for model in models.values():
            model.close()
        ray.shutdown()


if __name__ == "__main__":
    main()
