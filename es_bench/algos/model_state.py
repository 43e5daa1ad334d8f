"""es_bench's own state in an SB3 model zip, stored as JSON and ``.npy`` arrays, never pickled.

Stable-Baselines3 writes a model zip with ``data`` (a JSON file in which every value that is not
JSON is a base64 cloudpickle), ``policy.pth`` (weights) and a few text entries. What es_bench
adds to a :class:`~es_bench.algos.population_algorithm.PopulationAlgorithm` (the ES optimiser's
state, the observation statistics, the episode-seed generator and every hyperparameter es_bench
defines) is kept out of ``data`` and written beside it:

- ``es_bench/state.json``: ``{"format": 1, "fields": {...}, "objects": {...}}``, where
  ``fields`` are the plain attributes and ``objects`` the strategy's ``state_dict()``, the
  observation statistics and the generator state, as JSON trees;
- ``es_bench/arrays/<n>.npy``: every array of those trees (NumPy's ``.npy`` format, written and
  read with ``allow_pickle=False``), referenced from the JSON as ``{"__ndarray__": name}``
  (``"scalar": true`` for a NumPy scalar, kept with its dtype).

Reading these entries runs no unpickler. The rest of the zip is SB3's and is loaded by SB3 (its
pickled spaces, policy class and schedules: trusted sources only, see docs/security.md).

Zips written before this format hold the three objects as cloudpickles in ``data``; they are
read with :func:`legacy_object`, an unpickler that can build only the few NumPy, SB3 and
es_bench classes those pickles contain.
"""

from __future__ import annotations

import io
import json
import pickle
import zipfile
from collections.abc import Callable
from typing import Any

import numpy as np
from stable_baselines3.common.running_mean_std import RunningMeanStd

from es_bench.errors import ConfigError

STATE_ENTRY = "es_bench/state.json"
ARRAY_PREFIX = "es_bench/arrays/"
FORMAT = 1
#: The attributes SB3's ``BaseAlgorithm`` sets (2.x): saved in ``data`` by SB3, pickled when not JSON.
#: Every other attribute of a PopulationAlgorithm is es_bench's and goes to ``es_bench/state.json``.
SB3_FIELDS = frozenset({
    "_current_progress_remaining", "_custom_logger", "_episode_num", "_last_episode_starts",
    "_last_obs", "_last_original_obs", "_logger", "_n_updates", "_num_timesteps_at_start",
    "_stats_window_size", "_total_timesteps", "_vec_normalize_env", "action_noise", "action_space",
    "device", "env", "ep_info_buffer", "ep_success_buffer", "learning_rate", "lr_schedule", "n_envs",
    "num_timesteps", "observation_space", "policy", "policy_class", "policy_kwargs", "sde_sample_freq",
    "seed", "start_time", "tensorboard_log", "use_sde", "verbose",
})
_ARRAY_KEY = "__ndarray__"
_BIT_GENERATORS = ("PCG64", "PCG64DXSM", "MT19937", "Philox", "SFC64")
_DAMAGED = "save the model again or load a copy you trust"


# ---------------------------------------------------------------------- JSON trees with arrays
def encode_tree(value: Any, arrays: dict[str, np.ndarray], where: str) -> Any:
    """Turn ``value`` into JSON, moving arrays and NumPy scalars into ``arrays`` by name.

    Args:
        value: ``None``, bool, int, float, str, list, str-keyed dict, ``np.ndarray`` or NumPy
            scalar (nested freely).
        arrays: Filled with ``entry name -> array``.
        where: The field being encoded (for messages).

    Raises:
        ConfigError: For any other type (it would have to be pickled).
    """
    if value is None or isinstance(value, (bool, int, float, str)):
        return value
    if isinstance(value, (np.ndarray, np.generic)):
        array = np.asarray(value)
        if array.dtype.hasobject:
            raise _unstorable(where, "an object array")
        name = f"{ARRAY_PREFIX}{len(arrays)}.npy"
        arrays[name] = array
        return {_ARRAY_KEY: name, "scalar": True} if isinstance(value, np.generic) else {_ARRAY_KEY: name}
    if isinstance(value, list):
        return [encode_tree(v, arrays, f"{where}[{i}]") for i, v in enumerate(value)]
    if isinstance(value, dict):
        if not all(isinstance(k, str) for k in value) or _ARRAY_KEY in value:
            raise _unstorable(where, "a dict whose keys are not all strings (or use '__ndarray__')")
        return {k: encode_tree(v, arrays, f"{where}.{k}") for k, v in value.items()}
    raise _unstorable(where, f"a {type(value).__name__}")


def _unstorable(where: str, what: str) -> ConfigError:
    return ConfigError(
        f"cannot save {where}: it holds {what}, and es_bench stores its own fields as JSON or arrays "
        "only; give plain numbers, strings, lists, dicts or arrays"
    )


def decode_tree(node: Any, read_array: Callable[[str], np.ndarray], where: str) -> Any:
    """Invert :func:`encode_tree`, reading each referenced array with ``read_array``."""
    if isinstance(node, list):
        return [decode_tree(v, read_array, where) for v in node]
    if not isinstance(node, dict):
        return node
    if _ARRAY_KEY in node:
        name = node[_ARRAY_KEY]
        if not isinstance(name, str) or not name.startswith(ARRAY_PREFIX):
            raise damaged(f"{where} refers to array entry {name!r}, not one under {ARRAY_PREFIX}")
        array = read_array(name)
        return array[()] if node.get("scalar") is True else array
    return {k: decode_tree(v, read_array, f"{where}.{k}") for k, v in node.items()}


def damaged(problem: str) -> ConfigError:
    """A one-line error for an es_bench state that cannot be read back."""
    return ConfigError(f"the model zip's es_bench state is damaged: {problem}; {_DAMAGED}")


# ---------------------------------------------------------------------- the zip entries
def append_state(buffer: io.BytesIO, fields: dict[str, Any], objects: dict[str, Any]) -> None:
    """Add ``es_bench/state.json`` and its ``.npy`` arrays to the zip held in ``buffer``.

    Args:
        buffer: A zip written by SB3's ``save`` (kept open, appended to).
        fields: Plain attributes (JSON trees, arrays allowed).
        objects: Encoded objects (see :func:`rms_state`, :func:`generator_state` and the
            strategy's ``state_dict()``).
    """
    arrays: dict[str, np.ndarray] = {}
    tree = {
        "format": FORMAT,
        "fields": {k: encode_tree(v, arrays, k) for k, v in fields.items()},
        "objects": {k: encode_tree(v, arrays, k) for k, v in objects.items()},
    }
    with zipfile.ZipFile(buffer, mode="a") as archive:
        archive.writestr(STATE_ENTRY, json.dumps(tree))
        for name, array in arrays.items():
            out = io.BytesIO()
            np.save(out, array, allow_pickle=False)
            archive.writestr(name, out.getvalue())


def read_state(archive: zipfile.ZipFile) -> tuple[dict[str, Any], dict[str, Any]] | None:
    """Read ``(fields, objects)`` written by :func:`append_state`; None for a zip without them.

    Raises:
        ConfigError: If the entries are malformed.
    """
    names = set(archive.namelist())
    if STATE_ENTRY not in names:
        return None
    try:
        tree = json.loads(archive.read(STATE_ENTRY).decode("utf-8"))
    except (UnicodeDecodeError, ValueError) as exc:
        raise damaged(f"{STATE_ENTRY} is not JSON ({exc})") from None
    if not isinstance(tree, dict) or tree.get("format") != FORMAT:
        got = tree.get("format") if isinstance(tree, dict) else type(tree).__name__
        raise damaged(f"{STATE_ENTRY} has format {got!r}, this es_bench reads format {FORMAT}")
    parts = [tree.get("fields"), tree.get("objects")]
    if not all(isinstance(p, dict) for p in parts):
        raise damaged(f"{STATE_ENTRY} needs the mappings 'fields' and 'objects'")

    def read_array(name: str) -> np.ndarray:
        if name not in names:
            raise damaged(f"array entry {name!r} is missing")
        try:
            return np.lib.format.read_array(io.BytesIO(archive.read(name)), allow_pickle=False)
        except (ValueError, OSError, EOFError) as exc:
            raise damaged(f"{name} is not a plain .npy array ({' '.join(str(exc).split())})") from None

    fields, objects = (
        {k: decode_tree(v, read_array, k) for k, v in part.items()} for part in parts
    )
    return fields, objects


# ---------------------------------------------------------------------- objects <-> trees
def rms_state(rms: RunningMeanStd | None) -> dict[str, Any] | None:
    """The observation statistics as arrays and a count (None stays None)."""
    if rms is None:
        return None
    return {"mean": np.asarray(rms.mean), "var": np.asarray(rms.var), "count": rms.count}


def rms_from_state(state: Any) -> RunningMeanStd | None:
    """Rebuild :func:`rms_state`'s statistics, checking their shapes and types."""
    if state is None:
        return None
    if not isinstance(state, dict) or set(state) != {"mean", "var", "count"}:
        raise damaged("obs_rms needs exactly 'mean', 'var' and 'count'")
    mean, var, count = state["mean"], state["var"], state["count"]
    arrays_ok = all(isinstance(a, np.ndarray) and a.dtype.kind == "f" for a in (mean, var))
    if not arrays_ok or mean.shape != var.shape:
        raise damaged("obs_rms mean and var must be float arrays of one shape")
    if isinstance(count, bool) or not isinstance(count, (int, float, np.integer, np.floating)):
        raise damaged(f"obs_rms count must be a number, got {type(count).__name__}")
    rms = RunningMeanStd(shape=mean.shape)
    rms.mean, rms.var, rms.count = mean, var, count
    return rms


def generator_state(rng: np.random.Generator | None) -> dict[str, Any] | None:
    """A NumPy ``Generator`` as its bit generator's state (None stays None)."""
    return None if rng is None else rng.bit_generator.state


def generator_from_state(state: Any) -> np.random.Generator | None:
    """Rebuild a ``Generator`` from :func:`generator_state` (NumPy's own bit generators only)."""
    if state is None:
        return None
    name = state.get("bit_generator") if isinstance(state, dict) else None
    if name not in _BIT_GENERATORS:
        raise damaged(f"_episode_rng names bit generator {name!r}; expected one of {_BIT_GENERATORS}")
    bit_generator = getattr(np.random, name)()
    try:
        bit_generator.state = state
    except (TypeError, ValueError, KeyError) as exc:
        raise damaged(f"_episode_rng state is invalid ({exc})") from None
    return np.random.Generator(bit_generator)


# ---------------------------------------------------------------------- zips of es_bench 0.1.0
_LEGACY_GLOBALS = {
    ("es_bench.algos.es_core", "OpenAIES"),
    ("stable_baselines3.common.running_mean_std", "RunningMeanStd"),
    ("numpy", "dtype"),
    ("numpy", "ndarray"),
    *((core, name) for core in ("numpy.core.numeric", "numpy._core.numeric") for name in ("_frombuffer",)),
    *(
        (core, name)
        for core in ("numpy.core.multiarray", "numpy._core.multiarray")
        for name in ("_reconstruct", "scalar")
    ),
    ("numpy.random._pickle", "__generator_ctor"),
    ("numpy.random._pickle", "__bit_generator_ctor"),
    ("numpy.random._pcg64", "PCG64"),
    ("numpy.random.bit_generator", "SeedSequence"),
    ("numpy.random.bit_generator", "__pyx_unpickle_SeedSequence"),
}


class _LegacyUnpickler(pickle.Unpickler):
    """An unpickler that can build only what es_bench 0.1.0 pickled into its zips."""

    def find_class(self, module: str, name: str) -> Any:
        if (module, name) not in _LEGACY_GLOBALS:
            raise pickle.UnpicklingError(f"{module}.{name} is not allowed here")
        return super().find_class(module, name)


def legacy_object(field: str, item: Any, expected: type) -> Any:
    """Read an es_bench field of a zip written before :data:`FORMAT` existed.

    Args:
        field: The field name (``es``, ``obs_rms``, ``_episode_rng``).
        item: Its value in SB3's ``data`` JSON: ``None`` or ``{":serialized:": base64, ...}``.
        expected: The class the object must be.

    Raises:
        ConfigError: If the pickle needs anything else than those few classes, or is damaged.
    """
    if item is None:
        return None
    import base64
    import binascii

    try:
        payload = base64.b64decode(item[":serialized:"].encode(), validate=True)
        obj = _LegacyUnpickler(io.BytesIO(payload)).load()
    except (pickle.UnpicklingError, binascii.Error, TypeError, KeyError, ValueError, AttributeError,
            EOFError, IndexError) as exc:
        raise ConfigError(
            f"cannot load {field!r} of this older model zip: {' '.join(str(exc).split())}; es_bench reads "
            "only the NumPy and es_bench objects its own 0.1.0 zips held"
        ) from None
    if not isinstance(obj, expected):
        raise ConfigError(
            f"cannot load {field!r} of this older model zip: it holds a {type(obj).__name__}, "
            f"expected {expected.__name__}"
        )
    return obj


__all__ = [
    "ARRAY_PREFIX",
    "FORMAT",
    "SB3_FIELDS",
    "STATE_ENTRY",
    "append_state",
    "damaged",
    "decode_tree",
    "encode_tree",
    "generator_from_state",
    "generator_state",
    "legacy_object",
    "read_state",
    "rms_from_state",
    "rms_state",
]
