"""A small run directory with synthetic-but-real-schema results, written via the Store API.

Every run is evaluated at t = 0, 10, ..., 100 training seconds (1000 env steps per second, 2 CPU
seconds per second) with return ``k * t / 100`` for a per-seed integer slope ``k``, so every
statistic is computable by hand:

    entry  grid        slopes k (seeds 0..3)   final returns   time to 5 (25%)   time to 10 (50%)
    es     sigma=0.01  10, 20, 30, 40          10 20 30 40     50 30 20 20       100 50 40 30
    es     sigma=0.1   0, 1, 2, 30             0 1 2 30        -  -  -  20       -   -  -  40
    dqn    -           5, 6, 7, 8              5 6 7 8         100 90 80 70      never
    es_dqn (pretrained from es, 20 s / 20,000 steps of ES charged)
                       9, 10, 11, 12           9 10 11 12      60 50 50 50       -  100 100 90

plus one failed dqn run (seed 4). Thresholds: random 0, optimal 20 -> 25% = 5, 50% = 10.

By default the store holds what a schema-1 run recorded. ``build``'s keywords add the conditions
of schema 2 and friends: ``dirty`` (the session's git tree), ``cpu_ratios`` (training CPU seconds
per second of a run, by ``(entry, grid_index, seed)``; 2.0 otherwise), ``record_conditions``
(store ``cpu_wall_ratio``, ``load_average`` = 1.5 and, per threshold, ``prev_steps``),
``trivial`` (the trivial return stored with every threshold), ``definition`` (the protocol's
``threshold.definition``) and ``steps_scale`` (env steps per training second of an entry's runs,
as a multiple of the default 1000).
"""

from __future__ import annotations

import hashlib
import json
import sqlite3
from collections.abc import Mapping
from pathlib import Path

from es_bench.protocols.store import (
    CurvePoint,
    FinalMetrics,
    RunRecord,
    Store,
    ThresholdRecord,
)

SEEDS = (0, 1, 2, 3)
TIMES = tuple(range(0, 101, 10))
FRACTIONS = {0.25: 5.0, 0.5: 10.0}
GROUPS = [  # entry, algo, grid_index, grid_point, pretrain_from, slopes
    ("es", "ESAlgo", 0, {"sigma": 0.01}, None, (10, 20, 30, 40)),
    ("es", "ESAlgo", 1, {"sigma": 0.1}, None, (0, 1, 2, 30)),
    ("dqn", "DQN", 0, {}, None, (5, 6, 7, 8)),
    ("es_dqn", "DQN", 0, {}, "es", (9, 10, 11, 12)),
]
PROTOCOL = {
    "name": "tiny-synthetic",
    "description": "Synthetic results for the report tests.",
    "env": {"id": "FlappyBird-v0", "kwargs": {}},
    "seeds": list(SEEDS),
    "budget": {"timesteps": None, "seconds": 100.0},
    "threshold": {"fractions": [0.25, 0.5], "reference": {"random": 0.0, "optimal": 20.0}},
    "algorithms": {
        "es": {"algo": "ESAlgo", "grid": {"sigma": [0.01, 0.1]}, "budget": None, "pretrain": None},
        "dqn": {"algo": "DQN", "grid": {}, "budget": None, "pretrain": None},
        "es_dqn": {
            "algo": "DQN",
            "grid": {},
            "budget": None,
            "pretrain": {
                "from": "es",
                "timesteps": 20000,
                "seconds": None,
                "counts_toward_budget": True,
            },
        },
    },
}
PROVENANCE = {  # the layout of es_bench.protocols.execution.provenance.collect()
    "es_bench": "0.1.0",
    "python": "3.12.0",
    "packages": {"numpy": "2.0"},
    "git": {"commit": "0123456789abcdef0123", "dirty": False},
    "machine": {
        "hostname": "h",
        "cpu": "Synthetic CPU",
        "cpu_count": 4,
        "usable_cores": 2,
        "memory_gib": 8.0,
    },
    "jobs": 2,
    "threads_per_run": 1,
}
COMMAND = "es-bench run protocols/quick/tiny.yaml --out runs/tiny"


def _returns(k: int) -> list[float]:
    return [k * t / 100 for t in TIMES]


def build(
    run_dir: Path,
    *,
    name: str = PROTOCOL["name"],
    env_id: str = "FlappyBird-v0",
    dirty: bool = False,
    cpu_ratios: Mapping[tuple[str, int, int], float] | None = None,
    record_conditions: bool = False,
    trivial: float | None = None,
    definition: str | None = None,
    steps_scale: Mapping[str, float] | None = None,
) -> Path:
    """Write the synthetic run directory and return it (see the module docstring)."""
    protocol = json.loads(json.dumps(PROTOCOL))
    protocol["name"] = name
    protocol["env"]["id"] = env_id
    if definition is not None:
        protocol["threshold"]["definition"] = definition
    provenance = json.loads(json.dumps(PROVENANCE))
    provenance["git"]["dirty"] = dirty
    cpu_ratios = cpu_ratios or {}
    with Store(run_dir, create=True) as store:
        store.init_protocol(
            name=name,
            protocol_hash=hashlib.sha256(json.dumps(protocol).encode()).hexdigest(),
            yaml_text="# synthetic\n",
            resolved=protocol,
            source_path="protocols/quick/tiny.yaml",
        )
        session = store.begin_session(COMMAND, provenance)
        records = []
        for entry, algo, gi, gp, pre, slopes in GROUPS:
            for seed, k in zip(SEEDS, slopes, strict=True):
                cfg = {"entry": entry, "grid": gp, "seed": seed, "env": {"id": env_id}, "k": k}
                rid = hashlib.sha256(json.dumps(cfg, sort_keys=True).encode()).hexdigest()[:16]
                records.append(
                    (RunRecord(rid, f"{entry} seed={seed}", entry, algo, seed, gi, gp, pre, cfg), k)
                )
        failed_cfg = {"entry": "dqn", "seed": 4}
        failed = RunRecord("failed-dqn-4", "dqn seed=4", "dqn", "DQN", 4, 0, {}, None, failed_cfg)
        store.register_runs([r for r, _ in records] + [failed])
        for rec, k in records:
            attempt = store.claim_run(rec.run_id, session)
            returns = _returns(k)
            pre_s = 20.0 if rec.pretrain_from else 0.0
            cpu = cpu_ratios.get((rec.entry, rec.grid_index, rec.seed), 2.0)
            per_second = int(1000 * (steps_scale or {}).get(rec.entry, 1.0))
            for i, (t, ret) in enumerate(zip(TIMES, returns, strict=True)):
                phase = "pretrain" if rec.pretrain_from and t < pre_s else "train"
                store.add_eval(
                    rec.run_id,
                    attempt,
                    CurvePoint(
                        rec.run_id,
                        i,
                        phase,
                        per_second * t,
                        float(t),
                        cpu * t,
                        1.5 * t,
                        ret,
                        0.5,
                        10,
                        50.0,
                        (ret - 0.5, ret + 0.5),
                    ),
                )
            thresholds = []
            for frac, value in FRACTIONS.items():
                hit = next((i for i, r in enumerate(returns) if r >= value), None)
                t = TIMES[hit] if hit is not None else TIMES[-1]
                prev = per_second * TIMES[hit - 1] if record_conditions and hit else None
                thresholds.append(
                    ThresholdRecord(
                        rec.run_id,
                        frac,
                        value,
                        hit is not None,
                        float(t),
                        per_second * t,
                        cpu * t,
                        hit,
                        prev,
                        trivial,
                    )
                )
            final = FinalMetrics(
                rec.run_id,
                returns[-1],
                0.5,
                per_second * 100,
                100.0,
                cpu * 100.0,
                150.0,
                int(per_second * pre_s),
                pre_s,
                sum(returns) / len(returns),
                sum(returns) / len(returns),
                len(TIMES),
                "seconds",
                cpu if record_conditions else None,
                1.5 if record_conditions else None,
            )
            store.finish_run(rec.run_id, attempt, final, thresholds)
        attempt = store.claim_run(failed.run_id, session)
        store.fail_run(failed.run_id, attempt, "RuntimeError: boom\nTraceback...")
        store.end_session(session)
    return run_dir


#: One run of :func:`build_configurations`: entry, algo, grid index, grid point, seed, final
#: return, env steps to the 25% threshold (None: censored at BUDGET_STEPS), extra config keys.
ConfigRun = tuple[str, str, int, dict, int, float, "int | None", dict]
BUDGET_STEPS = 10_000


def build_configurations(run_dir: Path, algorithms: Mapping[str, dict], runs: list[ConfigRun]) -> Path:
    """A store whose runs have chosen objectives: two evaluations each (0 and BUDGET_STEPS steps).

    Each run reaches the 25% threshold (return 5) at the steps given, or never (None, censored
    at the budget); its final return is given. ``algorithms`` is the stored protocol's
    ``algorithms`` section (where ``es-bench importance`` reads a search's space).
    """
    protocol = {**json.loads(json.dumps(PROTOCOL)), "algorithms": dict(algorithms)}
    protocol["threshold"] = {"fractions": [0.25], "reference": {"random": 0.0, "optimal": 20.0}}
    with Store(run_dir, create=True) as store:
        store.init_protocol(
            name="configurations",
            protocol_hash="0" * 64,
            yaml_text="# synthetic\n",
            resolved=protocol,
            source_path="configurations.yaml",
        )
        session = store.begin_session(COMMAND, PROVENANCE)
        records = []
        for entry, algo, gi, gp, seed, final, steps, extra in runs:
            cfg = {"entry": entry, "grid": gp, "seed": seed, "env": {"id": "FlappyBird-v0"}, **extra}
            rid = hashlib.sha256(json.dumps(cfg, sort_keys=True).encode()).hexdigest()[:12]
            record = RunRecord(rid, f"{entry} seed={seed}", entry, algo, seed, gi, gp, None, cfg)
            records.append((record, final, steps))
        store.register_runs([r for r, _, _ in records])
        for rec, final, steps in records:
            attempt = store.claim_run(rec.run_id, session)
            for i, (t, ret) in enumerate(((0, 0.0), (BUDGET_STEPS, final))):
                s = t / 1000
                point = CurvePoint(rec.run_id, i, "train", t, s, s, s, ret, 0.0, 1, 10.0, (ret,))
                store.add_eval(rec.run_id, attempt, point)
            reached = steps is not None
            at = steps if reached else BUDGET_STEPS
            index = 1 if reached else None
            threshold = ThresholdRecord(rec.run_id, 0.25, 5.0, reached, at / 1000, at, at / 1000, index)
            half = final / 2
            totals = (BUDGET_STEPS, 10.0, 10.0, 10.0, 0, 0.0, half, half, 2, "timesteps")
            metrics = FinalMetrics(rec.run_id, final, 0.0, *totals)
            store.finish_run(rec.run_id, attempt, metrics, [threshold])
        store.end_session(session)
    return run_dir


def add_session(
    run_dir: Path,
    where: str,
    *,
    cpu: str | None = "Synthetic CPU",
    dirty: bool = False,
    commit: str | None = None,
    command: str = "es-bench run p.yaml --out store",
) -> None:
    """Record a second session (id 2) and make it the one that ran the runs ``where`` selects.

    Args:
        run_dir: A store made by :func:`build`.
        where: An SQL condition on the ``runs`` table, e.g. ``"entry = 'dqn'"``.
        cpu: The session's ``machine.cpu`` (None: a provenance without a machine).
        dirty: Whether its git tree was dirty.
        commit: Its commit (default: the first session's).
        command: Its command line.
    """
    provenance = json.loads(json.dumps(PROVENANCE))
    provenance["git"]["dirty"] = dirty
    if commit is not None:
        provenance["git"]["commit"] = commit
    if cpu is None:
        del provenance["machine"]
    else:
        provenance["machine"]["cpu"] = cpu
    con = sqlite3.connect(run_dir / "store.sqlite")
    with con:
        con.execute(
            "INSERT INTO sessions(session_id, started_at, finished_at, command, provenance) "
            "VALUES (2, 1, 2, ?, ?)",
            (command, json.dumps(provenance)),
        )
        con.execute(f"UPDATE runs SET session_id = 2 WHERE {where}")
    con.close()


def set_stop_reason(run_dir: Path, reason: str) -> None:
    """Make every finished run of a store stopped by ``reason`` (``"timesteps"`` or ``"seconds"``)."""
    con = sqlite3.connect(run_dir / "store.sqlite")
    with con:
        con.execute("UPDATE final SET stop_reason = ?", (reason,))
    con.close()
