"""es_bench's own state in a model zip is JSON and .npy arrays: nothing of it is ever unpickled.

SB3's part of the zip (spaces, policy class, schedules) stays SB3's cloudpickle, to be loaded
from trusted sources only (docs/security.md); these tests check es_bench's part: what is written,
that a crafted pickle in an es_bench field is refused without running, and that zips of es_bench
0.1.0 still load (their es_bench fields through an unpickler that builds only what they held).
"""

from __future__ import annotations

import base64
import io
import json
import pickle
import zipfile
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from stable_baselines3.common import save_util

from es_bench.algos import ESAlgo
from es_bench.algos.model_state import ARRAY_PREFIX, SB3_FIELDS, STATE_ENTRY
from es_bench.errors import ConfigError

DATA = Path(__file__).parent / "data"
LEGACY = DATA / "esalgo_0.1.0_cartpole.sb3"
Change = Callable[[dict[str, bytes]], dict[str, bytes]]
ES_BENCH_FIELDS = ("es", "obs_rms", "_episode_rng", "sigma", "population_size", "backend_kwargs")


class _Boom:
    """Unpickling this writes a file: the payload of a crafted zip."""

    def __init__(self, path: Path) -> None:
        self.path = path

    def __reduce__(self) -> tuple:
        return (exec, (f"open({str(self.path)!r}, 'w').write('boom')",))


def _pickled(marker: Path) -> dict[str, str]:
    """SB3's JSON form of a pickled value (what ``data_to_json`` writes), holding a live payload."""
    payload = base64.b64encode(pickle.dumps(_Boom(marker))).decode()
    return {":type:": "<class 'object'>", ":serialized:": payload}


def _model(seed: int = 0) -> ESAlgo:
    return ESAlgo("MlpPolicy", "CartPole-v1", population_size=4, seed=seed, backend="serial",
                  policy_kwargs={"net_arch": [8]})


@pytest.fixture(scope="module")
def saved(tmp_path_factory: pytest.TempPathFactory) -> Path:
    model = _model()
    model.learn(10**9, callback=lambda _l, _g: model._n_updates < 2, log_interval=None)
    path = tmp_path_factory.mktemp("zips") / "m.zip"
    model.save(path)
    return path


def _entries(path: Path) -> dict[str, bytes]:
    with zipfile.ZipFile(path) as archive:
        return {name: archive.read(name) for name in archive.namelist()}


def _write(path: Path, entries: dict[str, bytes]) -> Path:
    with zipfile.ZipFile(path, "w") as archive:
        for name, content in entries.items():
            archive.writestr(name, content)
    return path


def _with_data(entries: dict[str, bytes], **changes: object) -> dict[str, bytes]:
    data = json.loads(entries["data"])
    data.update(changes)
    return {**entries, "data": json.dumps(data).encode()}


def test_the_payload_is_live_under_a_plain_unpickler(tmp_path: Path) -> None:
    """Control: SB3's own JSON reader runs the crafted payload (so the tests below mean something)."""
    marker = tmp_path / "boom"
    save_util.json_to_data(json.dumps({"es": _pickled(marker)}))
    assert marker.exists()


def test_es_bench_fields_are_json_and_npy_not_pickles(saved: Path) -> None:
    entries = _entries(saved)
    data = json.loads(entries["data"])
    pickled = {k for k, v in data.items() if isinstance(v, dict) and ":serialized:" in v}
    assert pickled <= SB3_FIELDS  # SB3's own (spaces, policy class, schedule, buffers)
    assert not set(ES_BENCH_FIELDS) & set(data)
    state = json.loads(entries[STATE_ENTRY])
    assert state["format"] == 1
    assert set(ES_BENCH_FIELDS) <= {*state["fields"], *state["objects"]}
    assert state["objects"]["es"]["rng_state"]["bit_generator"] == "PCG64"
    arrays = [n for n in entries if n.startswith(ARRAY_PREFIX)]
    assert arrays and all(n.endswith(".npy") for n in arrays)
    for name in arrays:
        raw = entries[name]
        assert raw.startswith(b"\x93NUMPY") and b"\x80\x04" not in raw[:10]  # npy, not a pickle
        array = np.lib.format.read_array(io.BytesIO(raw), allow_pickle=False)
        assert not array.dtype.hasobject
    es_bench_entries = {n for n in entries if n.startswith("es_bench/")}
    assert es_bench_entries == {STATE_ENTRY, *arrays}
    assert {n for n in entries if n.endswith(".pth")} == {"policy.pth", "pytorch_variables.pth"}  # SB3's


def test_loading_a_new_zip_unpickles_no_es_bench_object(saved: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    loaded_types = _spy_on_sb3_unpickling(monkeypatch)
    model = ESAlgo.load(saved)
    assert model.es is not None and model.obs_rms is not None and model._episode_rng is not None
    assert loaded_types and not {"OpenAIES", "RunningMeanStd", "Generator"} & set(loaded_types)


def test_saved_and_loaded_model_continues_bit_for_bit(tmp_path: Path) -> None:
    def gens(n: int):
        return lambda locals_, _g: locals_["self"]._n_updates < n

    straight = _model(seed=5)
    straight.learn(10**9, callback=gens(4), log_interval=None)
    half = _model(seed=5)
    half.learn(10**9, callback=gens(2), log_interval=None)
    buffer = io.BytesIO()
    half.save(buffer)  # file-like objects too
    buffer.seek(0)
    resumed = ESAlgo.load(buffer, env="CartPole-v1")
    resumed.learn(10**9, callback=gens(4), log_interval=None, reset_num_timesteps=False)
    np.testing.assert_array_equal(resumed.get_flat_params(), straight.get_flat_params())
    assert resumed.es.fingerprint() == straight.es.fingerprint()
    np.testing.assert_array_equal(resumed.obs_rms.mean, straight.obs_rms.mean)
    assert resumed.obs_rms.count == straight.obs_rms.count
    assert resumed._episode_rng.bit_generator.state == straight._episode_rng.bit_generator.state
    assert resumed.num_timesteps == straight.num_timesteps


@pytest.mark.parametrize("field", ["es", "obs_rms", "_episode_rng", "sigma", "backend_kwargs", "made_up"])
def test_a_pickle_in_an_es_bench_field_of_a_new_zip_is_refused_unrun(
    saved: Path, tmp_path: Path, field: str
) -> None:
    marker = tmp_path / "boom"
    crafted = _write(tmp_path / "crafted.zip", _with_data(_entries(saved), **{field: _pickled(marker)}))
    with pytest.raises(ConfigError, match=f"holds es_bench field\\(s\\) {field} as pickles in `data`"):
        ESAlgo.load(crafted)
    assert not marker.exists()


@pytest.mark.parametrize("field", ["es", "obs_rms", "_episode_rng", "sigma"])
def test_a_pickle_in_an_es_bench_field_of_an_old_zip_is_refused_unrun(tmp_path: Path, field: str) -> None:
    marker = tmp_path / "boom"
    crafted = _write(tmp_path / "crafted.zip", _with_data(_entries(LEGACY), **{field: _pickled(marker)}))
    message = f"cannot load {field!r} of this older model zip: builtins.exec is not allowed here"
    with pytest.raises(ConfigError, match=message):
        ESAlgo.load(crafted)
    assert not marker.exists()


def _spy_on_sb3_unpickling(monkeypatch: pytest.MonkeyPatch) -> list[str]:
    """Record the type of everything SB3's zip reader unpickles."""
    loaded_types: list[str] = []
    real = save_util.cloudpickle.loads

    def spy(payload: bytes) -> object:
        obj = real(payload)
        loaded_types.append(type(obj).__name__)
        return obj

    monkeypatch.setattr(save_util.cloudpickle, "loads", spy)
    return loaded_types


def test_an_old_zip_loads_with_no_full_unpickling_of_es_bench_state(monkeypatch: pytest.MonkeyPatch) -> None:
    loaded_types = _spy_on_sb3_unpickling(monkeypatch)
    with open(LEGACY, "rb") as f:
        model = ESAlgo.load(f, env="CartPole-v1")
    assert model._n_updates == 2 and type(model.es).__name__ == "OpenAIES"
    assert not {"OpenAIES", "RunningMeanStd", "Generator"} & set(loaded_types)


def test_an_object_array_in_the_state_is_refused_unrun(saved: Path, tmp_path: Path) -> None:
    marker = tmp_path / "boom"
    entries = _entries(saved)
    name = next(n for n in entries if n.startswith(ARRAY_PREFIX))
    out = io.BytesIO()
    np.save(out, np.array([_Boom(marker)], dtype=object), allow_pickle=True)
    crafted = _write(tmp_path / "crafted.zip", {**entries, name: out.getvalue()})
    with pytest.raises(ConfigError, match=f"es_bench state is damaged: {name} is not a plain .npy array"):
        ESAlgo.load(crafted)
    assert not marker.exists()


def _edit_state(edit: Callable[[dict], object]) -> Change:
    def change(entries: dict[str, bytes]) -> dict[str, bytes]:
        state = json.loads(entries[STATE_ENTRY])
        edit(state)
        return {**entries, STATE_ENTRY: json.dumps(state).encode()}

    return change


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (lambda e: {**e, STATE_ENTRY: b"{not json"}, "es_bench/state.json is not JSON"),
        (lambda e: {**e, STATE_ENTRY: b'{"format": 99, "fields": {}, "objects": {}}'}, "has format 99"),
        (lambda e: {k: v for k, v in e.items() if k != f"{ARRAY_PREFIX}0.npy"}, "is missing"),
        (_edit_state(lambda s: s["objects"]["_episode_rng"].update(bit_generator="os.system")),
         "names bit generator 'os.system'"),
        (_edit_state(lambda s: s["objects"]["es"]["theta"].update(__ndarray__="../../etc/passwd")),
         "refers to array entry '../../etc/passwd'"),
        (_edit_state(lambda s: s["objects"]["es"]["config"].update(num_params=3)), "state for 3 parameters"),
        (_edit_state(lambda s: s["objects"].update(made_up={})), "not es_bench's to restore: made_up"),
        (_edit_state(lambda s: s["fields"].update(policy_class="os:system")),
         "not es_bench's to restore: policy_class"),
        (_edit_state(lambda s: s["objects"].update(obs_rms={"mean": 1})), "obs_rms needs exactly"),
    ],
    ids=["not-json", "unknown-format", "missing-array", "foreign-bit-generator", "path-outside",
         "wrong-size", "unknown-object", "sb3-field", "bad-statistics"],
)
def test_a_damaged_state_is_one_line(saved: Path, tmp_path: Path, change: Change, message: str) -> None:
    crafted = _write(tmp_path / "crafted.zip", change(_entries(saved)))
    with pytest.raises(ConfigError, match="es_bench state is damaged") as info:
        ESAlgo.load(crafted)
    assert message in str(info.value) and "\n" not in str(info.value)


def test_not_a_zip_is_one_line(tmp_path: Path) -> None:
    path = tmp_path / "m.zip"
    path.write_bytes(b"not a zip")
    with pytest.raises(ConfigError, match=r"not a model zip \(File is not a zip file\); give a file"):
        ESAlgo.load(path)


def test_a_field_that_is_neither_json_nor_array_is_refused_at_save(tmp_path: Path) -> None:
    model = _model()
    model.backend_kwargs = {"scheduling_strategy": object()}
    with pytest.raises(ConfigError, match=r"cannot save backend_kwargs.scheduling_strategy: it holds a obj"):
        model.save(tmp_path / "m.zip")
    assert not (tmp_path / "m.zip").exists()


def test_numpy_scalars_keep_their_type(tmp_path: Path) -> None:
    model = ESAlgo("MlpPolicy", "CartPole-v1", population_size=np.int64(4), sigma=np.float32(0.1),
                   seed=0, backend="serial")
    model.save(tmp_path / "m.zip")
    loaded = ESAlgo.load(tmp_path / "m.zip")
    assert type(loaded.population_size) is np.int64 and loaded.population_size == 4
    assert type(loaded.sigma) is np.float32 and loaded.sigma == np.float32(0.1)
