"""The protocol schema: typed, validated models of a protocol YAML file.

These models check the shape and the values of each field (unknown keys are rejected); the
checks that need the outside world (is the env registered, does the algorithm exist, does it
take these hyperparameters, does a pretrain source exist) live in :mod:`es_bench.protocols.study.checks`.
Every key is documented in ``docs/protocols.md``; loading a file is
:func:`es_bench.protocols.study.loader.load_protocol`.
"""

from __future__ import annotations

import math
import re
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

_NAME = re.compile(r"^[A-Za-z][A-Za-z0-9_.\-]*$")

GEOMETRIC_RATIO = 1.25
"""Default ``eval.ratio``: every gap of the geometric schedule at most 20% of its step count."""

GEOMETRIC_KEYS = ("first_steps", "ratio", "max_gap_steps")
"""The keys of the geometric evaluation schedule (left out of run configs when unset)."""

MAX_RUNS = 10_000
"""The most runs one protocol may expand to (entries x grid points x seeds), counted before any
run is built; a larger study is several protocols (or a smaller grid)."""

MAX_RUN_VALUES = 2_000_000
"""The most values the grid points' configurations may hold together (each grid point of an entry
copies and hashes the whole entry): bounds a long grid over a large entry."""

SEED_LIMIT = 2**32
"""Seeds are integers in ``[0, SEED_LIMIT)``: NumPy's ``np.random.seed`` (which SB3's
``set_random_seed`` calls) takes no more, and the store keeps them as SQLite integers."""

MAX_STEPS = 2**62
"""The largest env-step count a protocol may give (steps are stored as signed 64-bit integers)."""

MAX_VECTOR_ENVS = 1024
"""The most sub-envs one vector env may hold (``n_envs``, ``eval.episodes``): each is a live env in
the run's process."""

DEFAULT_STALL_TIMEOUT_SECONDS = 900.0
"""Default ``executor.stall_timeout_seconds``: a run with no heartbeat for this long has hung."""

DEFAULT_ATTEMPTS = 2
"""Default ``executor.attempts``: tries of a failing run in one ``es-bench run``, the first included."""

MAX_ATTEMPTS = 100
"""The most tries ``executor.attempts`` may ask for."""

DEFAULT_CHECKPOINT_EVERY_SECONDS = 300.0
"""Default ``executor.checkpoint_every_seconds``: seconds between two checkpoints of a run."""


class _Model(BaseModel):
    """Base of every protocol model: unknown keys are errors."""

    model_config = ConfigDict(extra="forbid", populate_by_name=True)


class EnvSpec(_Model):
    """The environment: a registered Gymnasium id and keyword arguments for ``gym.make``."""

    id: str = Field(min_length=1)
    kwargs: dict[str, Any] = Field(default_factory=dict)
    eval_kwargs: dict[str, Any] = Field(default_factory=dict)


class Budget(_Model):
    """How long a run trains: env steps and/or training wall-clock seconds (first hit stops)."""

    timesteps: int | None = Field(default=None, gt=0, le=MAX_STEPS)
    seconds: float | None = Field(default=None, gt=0, allow_inf_nan=False)

    @model_validator(mode="after")
    def _one_of(self) -> Budget:
        if self.timesteps is None and self.seconds is None:
            raise ValueError("give timesteps and/or seconds, e.g. {timesteps: 100000}")
        return self


class EvalSchedule(_Model):
    """When and how runs are evaluated (on a separate env, with the training clock paused).

    Three schedules, exactly one of them: every ``every_steps`` env steps, every
    ``every_seconds`` training seconds, or a geometric env-step schedule that is dense early:
    evaluations due at ``first_steps``, then each due point ``ratio`` times the previous one
    (rounded to whole steps), the gap capped at ``max_gap_steps`` so late evaluations stay
    regular. With ``ratio`` 1.25 every gap of the schedule is at most 20% of the step count it
    ends at; an evaluation happens at the first callback at or after its due point, so a
    threshold crossing is measured to within 20% plus at most one callback interval (one ES
    generation, which no schedule can split).
    """

    every_steps: int | None = Field(default=None, gt=0, le=MAX_STEPS)
    every_seconds: float | None = Field(default=None, gt=0, allow_inf_nan=False)
    first_steps: int | None = Field(default=None, gt=0, le=MAX_STEPS)
    ratio: float | None = None
    max_gap_steps: int | None = Field(default=None, gt=0, le=MAX_STEPS)
    episodes: int = Field(default=10, gt=0, le=MAX_VECTOR_ENVS)
    deterministic: bool = True
    max_episode_steps: int | None = Field(default=None, gt=0, le=MAX_STEPS)
    at_start: bool = True

    @field_validator("ratio")
    @classmethod
    def _ratio(cls, v: float | None) -> float | None:
        if v is not None and not (v > 1.0 and math.isfinite(v)):
            raise ValueError(
                f"ratio must be a finite number > 1, got {v}; e.g. 1.25 (each gap at most 20% of its step)"
            )
        return v

    @model_validator(mode="after")
    def _exactly_one(self) -> EvalSchedule:
        given = [self.every_steps, self.every_seconds, self.first_steps]
        if sum(x is not None for x in given) != 1:
            raise ValueError(
                "give exactly one of every_steps and every_seconds (or first_steps for a geometric "
                "schedule), e.g. {every_seconds: 10} or {first_steps: 1000, ratio: 1.25}"
            )
        if self.first_steps is None:
            for key in ("ratio", "max_gap_steps"):
                if getattr(self, key) is not None:
                    raise ValueError(
                        f"{key} belongs to the geometric schedule: give first_steps with it "
                        f"(e.g. {{first_steps: 1000, ratio: 1.25}}) or remove {key}"
                    )
        elif self.ratio is None:
            self.ratio = GEOMETRIC_RATIO
        return self

    def config(self) -> dict[str, Any]:
        """``model_dump()`` without the geometric keys when they are unset.

        This is what a run's resolved configuration holds (and its id hashes), so protocols
        written before the geometric schedule existed keep their run ids.
        """
        data = self.model_dump()
        if self.first_steps is None:
            for key in GEOMETRIC_KEYS:
                data.pop(key)
        return data


class Reference(_Model):
    """Explicit reference returns for the threshold (instead of the env's reference scores).

    ``trivial`` (optional) is the return of a trivial policy (do nothing, stand still, never
    flap); the tables mark thresholds at or below it.
    """

    random: float = Field(allow_inf_nan=False)
    optimal: float = Field(allow_inf_nan=False)
    trivial: float | None = Field(default=None, allow_inf_nan=False)

    @model_validator(mode="after")
    def _ordered(self) -> Reference:
        if self.optimal == self.random:
            raise ValueError("optimal must differ from random")
        return self


class Threshold(_Model):
    """Performance thresholds: fractions of the optimal return, by one of two definitions.

    ``definition: random_offset`` (the default): ``threshold = random + fraction * (optimal -
    random)``, a fraction of the way from the random to the optimal return. ``definition:
    paper``: ``threshold = fraction * optimal``, as the paper's text ("25% of the optimal
    reward") and its code (``reward >= 0.25 * max_y``) have it. ``reference: env`` (the
    default) takes ``random`` and ``optimal`` from ``es_bench.envs.reference_scores(env.id)``.
    """

    definition: Literal["random_offset", "paper"] = "random_offset"
    fractions: list[float] = Field(default_factory=lambda: [0.25], min_length=1)
    reference: Reference | None = None

    @model_validator(mode="before")
    @classmethod
    def _shorthand(cls, data: Any) -> Any:
        if isinstance(data, dict) and "fraction" in data:
            data = dict(data)
            if "fractions" in data:
                raise ValueError("give fraction (one) or fractions (a list), not both")
            data["fractions"] = [data.pop("fraction")]
        return data

    @field_validator("reference", mode="before")
    @classmethod
    def _env_reference(cls, v: Any) -> Any:
        if v == "env":
            return None
        if isinstance(v, str):
            raise ValueError(f"reference must be `env` or {{random: R, optimal: O}}, got {v!r}")
        return v

    @field_validator("fractions")
    @classmethod
    def _in_range(cls, v: list[float]) -> list[float]:
        for f in v:
            if not 0.0 < f <= 1.0:
                raise ValueError(f"each fraction must be in (0, 1], got {f}")
        if len(set(v)) != len(v):
            raise ValueError(f"fractions must be distinct, got {v}")
        return sorted(v)


class Pretrain(_Model):
    """ES pretraining of an entry: train the ES entry ``from`` first, then transfer its network.

    The ES phase's env steps and training seconds are charged to the pretrained run: its curve
    starts at t=0 with the ES phase and the fine-tuning phase continues the same clocks.
    """

    source: str = Field(alias="from", min_length=1)
    timesteps: int | None = Field(default=None, gt=0, le=MAX_STEPS)
    seconds: float | None = Field(default=None, gt=0, allow_inf_nan=False)
    hyperparams: dict[str, Any] = Field(default_factory=dict)
    transfer: dict[str, Any] = Field(default_factory=dict)
    fine_tune_defaults: bool = True
    prefill_steps: int = Field(default=0, ge=0, le=MAX_STEPS)
    prefill_epsilon: float | None = Field(default=None, ge=0, le=1)
    counts_toward_budget: bool = True

    @model_validator(mode="after")
    def _budget(self) -> Pretrain:
        if self.timesteps is None and self.seconds is None:
            raise ValueError("give the ES phase's timesteps and/or seconds, e.g. timesteps: 200000")
        return self


class VecNormalizeSpec(_Model):
    """Wrap the training VecEnv in SB3's ``VecNormalize`` (keyword arguments of it)."""

    norm_obs: bool = True
    norm_reward: bool = False
    clip_obs: float = Field(default=10.0, gt=0)
    clip_reward: float = Field(default=10.0, gt=0)
    gamma: float = Field(default=0.99, gt=0, le=1)


_SCALAR_CHOICE = (str, int, float, bool, type(None))


def _is_int(value: Any) -> bool:
    return type(value) is int


class SearchParam(_Model):
    """One searched value: a range ``{low, high, log?, step?}`` or a list ``{choices: [...]}``.

    A range whose ``low``, ``high`` (and ``step``) are all integers is searched over integers,
    any other over floats; ``log: true`` searches the logarithm (``low`` must be > 0).
    """

    low: int | float | None = Field(default=None, allow_inf_nan=False)
    high: int | float | None = Field(default=None, allow_inf_nan=False)
    log: bool = False
    step: int | float | None = Field(default=None, gt=0, allow_inf_nan=False)
    choices: list[Any] | None = None

    @model_validator(mode="after")
    def _shape(self) -> SearchParam:
        if self.choices is not None:
            extra = [k for k in ("low", "high", "step") if getattr(self, k) is not None] + (
                ["log"] if self.log else []
            )
            if extra:
                raise ValueError(f"give choices or a range (low, high), not both; remove {', '.join(extra)}")
            if not self.choices:
                raise ValueError("choices is empty; list at least one value, e.g. {choices: [32, 64]}")
            for value in self.choices:
                if type(value) not in _SCALAR_CHOICE:
                    raise ValueError(
                        f"choice {_short(value)} is not a plain value (a number, string, true/false or "
                        "null); search lists such as net_arch with a grid: instead"
                    )
            if len({repr(x) for x in self.choices}) != len(self.choices):
                raise ValueError(f"choices repeat a value: {_short(self.choices)}")
            return self
        if self.low is None or self.high is None:
            raise ValueError(
                "give a range {low: L, high: H} (with log: true or step: S if wanted) or {choices: [...]}"
            )
        if not self.low < self.high:
            raise ValueError(f"low must be below high, got low {self.low!r} and high {self.high!r}")
        if self.log and self.low <= 0:
            raise ValueError(f"log: true needs low > 0, got low {self.low!r}; raise low or drop log")
        if self.log and self.step is not None:
            raise ValueError("give log: true or step, not both (Optuna samples one or the other)")
        return self

    @property
    def is_int(self) -> bool:
        """A range over integers (low, high and step all integers)."""
        return (
            self.choices is None
            and _is_int(self.low)
            and _is_int(self.high)
            and (self.step is None or _is_int(self.step))
        )


TPE_STARTUP_TRIALS = 10
"""Default ``startup_trials`` of ``sampler: tpe``: random trials before TPE models the results
(Optuna's own default)."""
SEARCH_OBJECTIVES = {"steps_to_threshold": "minimize", "final_return": "maximize"}
"""The objectives of a ``search:`` and the direction each is optimised in."""


class Search(_Model):
    """An Optuna search over an entry's hyperparameters (instead of a ``grid:``).

    Each trial is the entry with the trial's values applied exactly like a grid point, run on
    ``seeds`` (default: the protocol's); its objective is the median over those seeds.
    """

    params: dict[str, SearchParam] = Field(min_length=1)
    trials: int = Field(gt=0, le=MAX_RUNS)
    sampler: Literal["tpe", "random"] = "tpe"
    seed: int = Field(default=0, ge=0, lt=SEED_LIMIT)
    startup_trials: int | None = Field(default=None, gt=0, le=MAX_RUNS)
    pruner: str = "none"
    objective: Literal["steps_to_threshold", "final_return"] = "steps_to_threshold"
    fraction: float | None = None
    censored_penalty: float = Field(default=1.0, ge=0, allow_inf_nan=False)
    seeds: list[int] | None = None

    @field_validator("pruner")
    @classmethod
    def _pruner(cls, v: str) -> str:
        if v != "none":
            raise ValueError(
                f"pruner {_short(v)} is not supported: a run is never stopped midway, so a pruner "
                "could not act on its evaluations; remove pruner (or write pruner: none)"
            )
        return v

    @field_validator("seeds", mode="before")
    @classmethod
    def _seeds(cls, v: Any) -> Any:
        if isinstance(v, int) and not isinstance(v, bool):
            if not 0 < v <= MAX_RUNS:
                raise ValueError(f"a seed count must be in 1..{MAX_RUNS:,}, got {v}; or give a list of seeds")
            return list(range(v))
        if isinstance(v, list):
            if not v:
                raise ValueError("seeds is empty; give a list of seeds or remove it (the protocol's seeds)")
            for i, seed in enumerate(v):
                _check_seed(i, seed)
            if len(set(v)) != len(v):
                raise ValueError(f"seeds must be distinct, got {_short(v)}; remove the repeat")
        return v

    @model_validator(mode="after")
    def _consistent(self) -> Search:
        if self.fraction is not None:
            if self.objective != "steps_to_threshold":
                raise ValueError(f"fraction belongs to objective: steps_to_threshold, not {self.objective}")
            if not 0.0 < self.fraction <= 1.0:
                raise ValueError(f"fraction must be in (0, 1], got {self.fraction}")
        if self.startup_trials is not None and self.sampler != "tpe":
            raise ValueError("startup_trials is the random warm-up of sampler: tpe; remove it")
        return self


class AlgorithmEntry(_Model):
    """One named algorithm configuration of the comparison."""

    algo: str = Field(min_length=1)
    policy: str = "MlpPolicy"
    hyperparams: dict[str, Any] = Field(default_factory=dict)
    policy_kwargs: dict[str, Any] = Field(default_factory=dict)
    n_envs: int = Field(default=1, gt=0, le=MAX_VECTOR_ENVS)
    env_kwargs: dict[str, Any] = Field(default_factory=dict)
    vec_normalize: VecNormalizeSpec | None = None
    pretrain: Pretrain | None = None
    budget: Budget | None = None
    grid: dict[str, list[Any]] = Field(default_factory=dict)
    search: Search | None = None
    label: str | None = None

    @field_validator("grid")
    @classmethod
    def _grid_values(cls, v: dict[str, list[Any]]) -> dict[str, list[Any]]:
        for key, values in v.items():
            if not values:
                raise ValueError(f"grid key {key!r} has no values; give a non-empty list")
            if len({repr(x) for x in values}) != len(values):
                raise ValueError(f"grid key {key!r} repeats a value: {values}")
        return v

    @model_validator(mode="after")
    def _grid_or_search(self) -> AlgorithmEntry:
        if self.search is not None and self.grid:
            both = [key for key in self.search.params if key in self.grid]
            if both:
                raise ValueError(
                    f"key {both[0]!r} is in both grid and search.params; a value is searched or "
                    "listed, not both: remove it from one"
                )
            raise ValueError(
                "give grid: or search:, not both (a search's trials are its configurations); "
                "move the grid values into search.params as {choices: [...]}"
            )
        return self


class Executor(_Model):
    """Where runs execute: ``local`` processes, ``jobs`` at a time, or ``ray`` tasks (``address``)."""

    kind: Literal["local", "ray"] = "local"
    jobs: int = Field(default=1, gt=0)
    threads_per_run: int = Field(default=1, gt=0)
    address: str | None = None
    # SB3 TensorBoard event files under RUN_DIR/tensorboard/<run_id>/; like every executor key,
    # in no run id and no protocol hash
    tensorboard: bool = False
    # fault guards (execution/faults.py): null turns one off; the ES_BENCH_* environment
    # variables override them; like every executor key, in no run id and no protocol hash
    stall_timeout_seconds: float | None = Field(
        default=DEFAULT_STALL_TIMEOUT_SECONDS, gt=0, allow_inf_nan=False
    )
    run_timeout_seconds: float | None = Field(default=None, gt=0, allow_inf_nan=False)
    attempts: int = Field(default=DEFAULT_ATTEMPTS, gt=0, le=MAX_ATTEMPTS, strict=True)
    checkpoint_every_seconds: float | None = Field(
        default=DEFAULT_CHECKPOINT_EVERY_SECONDS, ge=0, allow_inf_nan=False
    )


class Protocol(_Model):
    """A whole comparison: env, algorithms, seeds, budget, evaluation, threshold, executor."""

    name: str = Field(min_length=1)
    description: str = ""
    env: EnvSpec
    algorithms: dict[str, AlgorithmEntry] = Field(min_length=1)
    seeds: list[int] = Field(min_length=1)  # plain integers in [0, SEED_LIMIT): see _check_seed
    budget: Budget
    eval: EvalSchedule
    threshold: Threshold = Field(default_factory=Threshold)
    executor: Executor = Field(default_factory=Executor)
    save_models: bool = False

    @field_validator("name")
    @classmethod
    def _name(cls, v: str) -> str:
        if not _NAME.match(v):
            raise ValueError(
                f"name {_short(v)} must start with a letter and hold only letters, digits, '_', '-', '.'"
            )
        return v

    @field_validator("seeds", mode="before")
    @classmethod
    def _seeds(cls, v: Any) -> Any:
        if isinstance(v, int) and not isinstance(v, bool):
            if v <= 0:
                raise ValueError(f"a seed count must be >= 1, got {v}; or give a list of seeds")
            if v > MAX_RUNS:
                raise ValueError(
                    f"a seed count of {v:,} is over the limit of {MAX_RUNS:,} runs a protocol may "
                    "hold; give fewer seeds or split the study into several protocols"
                )
            return list(range(v))
        if isinstance(v, list):
            for i, seed in enumerate(v):
                _check_seed(i, seed)
        return v

    @field_validator("seeds")
    @classmethod
    def _distinct(cls, v: list[int]) -> list[int]:
        seen: set[int] = set()
        for seed in v:
            if seed in seen:
                raise ValueError(f"seeds must be distinct, got {seed} twice; remove the repeat")
            seen.add(seed)
        return v

    @field_validator("algorithms")
    @classmethod
    def _entry_names(cls, v: dict[str, AlgorithmEntry]) -> dict[str, AlgorithmEntry]:
        for key in v:
            if not _NAME.match(key):
                raise ValueError(
                    f"entry name {_short(key)} must start with a letter and hold only letters, "
                    "digits, '_', '-', '.'"
                )
        return v


def _check_seed(index: int, seed: Any) -> None:
    """One seed of a list: a plain integer (not a string, not true/false) in [0, SEED_LIMIT)."""
    if type(seed) is not int:
        raise ValueError(
            f"seeds[{index}] is {_short(seed)}, not an integer; write seeds as plain integers "
            "(no quotes, not true/false), e.g. seeds: [0, 1, 2] or seeds: 3"
        )
    if not 0 <= seed < SEED_LIMIT:
        raise ValueError(
            f"seeds[{index}] is {seed}, outside the seed range 0 to {SEED_LIMIT - 1} (NumPy's, "
            "which SB3 seeds with); pick a smaller seed"
        )


def _short(value: Any, limit: int = 60) -> str:
    """``repr(value)``, cut to ``limit`` characters."""
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."
