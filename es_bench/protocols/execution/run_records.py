"""The store record of a planned run (what ``register_runs`` keeps of a :class:`RunSpec`)."""

from __future__ import annotations

from es_bench.protocols.store import RunRecord
from es_bench.protocols.study.plan import RunSpec


def run_record(spec: RunSpec) -> RunRecord:
    """The pending :class:`RunRecord` of a planned run: its identity and resolved config."""
    return RunRecord(
        run_id=spec.run_id,
        label=spec.label,
        entry=spec.entry,
        algo=spec.algo,
        seed=spec.seed,
        grid_index=spec.grid_index,
        grid_point=spec.grid_point,
        pretrain_from=None if spec.pretrain is None else spec.pretrain.source,
        config=spec.config(),
    )
