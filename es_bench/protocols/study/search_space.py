"""How ``es-bench validate`` shows an entry's ``search:``: its trials, sampler, objective and space."""

from __future__ import annotations

from es_bench.protocols.study.schema import TPE_STARTUP_TRIALS, AlgorithmEntry, Protocol, Search, SearchParam


def _number(value: float | int) -> str:
    return f"{value:g}" if isinstance(value, float) else str(value)


def describe_param(key: str, param: SearchParam) -> str:
    """One searched value, e.g. ``hyperparams.learning_rate in [1e-05, 0.01] (log)``."""
    if param.choices is not None:
        return f"{key} in {{{', '.join(repr(c) if isinstance(c, str) else str(c) for c in param.choices)}}}"
    kind = "integers" if param.is_int else "floats"
    extra = ["log"] if param.log else []
    if param.step is not None:
        extra.append(f"step {_number(param.step)}")
    assert param.low is not None and param.high is not None
    return f"{key} in [{_number(param.low)}, {_number(param.high)}] ({', '.join([kind, *extra])})"


def describe_objective(protocol: Protocol, search: Search) -> str:
    """The objective in words, e.g. ``minimise env steps to 25% (censored: 2x the steps trained)``."""
    if search.objective == "final_return":
        return "maximise the final return (median over seeds)"
    fraction = search.fraction if search.fraction is not None else min(protocol.threshold.fractions)
    return (
        f"minimise env steps to the {fraction * 100:.6g}% threshold (median over seeds; a run that never "
        f"reaches it counts as {1 + search.censored_penalty:g}x the steps it trained)"
    )


def describe_search(protocol: Protocol, entry: AlgorithmEntry) -> list[str]:
    """``es-bench validate``'s lines for a search: its shape, its objective, then one line per key."""
    search = entry.search
    assert search is not None
    seeds = search.seeds if search.seeds is not None else protocol.seeds
    sampler = f"{search.sampler} sampler, seed {search.seed}"
    if search.sampler == "tpe":
        startup = TPE_STARTUP_TRIALS if search.startup_trials is None else search.startup_trials
        sampler += f", {startup} random startup trial(s)"
    shape = f"search: {search.trials} trial(s) x {len(seeds)} seed(s) ({sampler})"
    return [
        f"{shape}; {describe_objective(protocol, search)}",
        *(f"  {describe_param(key, param)}" for key, param in search.params.items()),
    ]
