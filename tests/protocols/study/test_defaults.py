"""No silent defaults: every learning setting of an entry, marked where the protocol left it out.

The listings are exact for Stable-Baselines3 2.x's DQN and PPO signatures: a new SB3 argument
shows up here (and in ``es-bench validate``) instead of changing results unnoticed.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch
from stable_baselines3 import DQN, PPO
from support.protocol_helpers import BASE, ES_BASE, write

from es_bench.algos import ESAlgo
from es_bench.cli import main
from es_bench.protocols.execution.runner import RESOLVED_DEFAULTS_KEY, run_protocol
from es_bench.protocols.store import Store
from es_bench.protocols.study import defaults
from es_bench.protocols.study.defaults import (
    Setting,
    entry_settings,
    list_settings,
    policy_defaults,
    settings_json,
    wrap_settings,
)
from es_bench.protocols.study.loader import load_protocol
from es_bench.protocols.study.plan import expand, resolve_thresholds

REPO = Path(__file__).resolve().parents[3]

DQN_LISTING = [
    "policy=MlpPolicy (es_bench default)",
    "learning_rate=0.0001 (SB3 default)",
    "buffer_size=1000",
    "learning_starts=100",
    "batch_size=32 (SB3 default)",
    "tau=1.0 (SB3 default)",
    "gamma=0.99 (SB3 default)",
    "train_freq=4 (SB3 default)",
    "gradient_steps=1 (SB3 default)",
    "replay_buffer_class=None (SB3 default)",
    "replay_buffer_kwargs=None (SB3 default)",
    "optimize_memory_usage=False (SB3 default)",
    "n_steps=1 (SB3 default)",
    "target_update_interval=10000 (SB3 default)",
    "exploration_fraction=0.1 (SB3 default)",
    "exploration_initial_eps=1.0 (SB3 default)",
    "exploration_final_eps=0.05 (SB3 default)",
    "max_grad_norm=10 (SB3 default)",
    "policy_kwargs.net_arch=[16]",
    "policy_kwargs.activation_fn=Tanh",
    "n_envs=1 (es_bench default)",
]

PPO_LISTING = [
    "policy=MlpPolicy (es_bench default)",
    "learning_rate=[0.0003, 0.001] (grid)",
    "n_steps=128",
    "batch_size=64",
    "n_epochs=2",
    "gamma=0.99 (SB3 default)",
    "gae_lambda=0.95 (SB3 default)",
    "clip_range=0.2 (SB3 default)",
    "clip_range_vf=None (SB3 default)",
    "normalize_advantage=True (SB3 default)",
    "ent_coef=0.0 (SB3 default)",
    "vf_coef=0.5 (SB3 default)",
    "max_grad_norm=0.5 (SB3 default)",
    "use_sde=False (SB3 default)",
    "sde_sample_freq=-1 (SB3 default)",
    "rollout_buffer_class=None (SB3 default)",
    "rollout_buffer_kwargs=None (SB3 default)",
    "target_kl=None (SB3 default)",
    "policy_kwargs.net_arch=[16]",
    "policy_kwargs.activation_fn=Tanh (SB3 default)",
    "n_envs=1 (es_bench default)",
]


def _settings(tmp_path: Path, text: str, entry: str) -> list[Setting]:
    return entry_settings(load_protocol(write(tmp_path, text)).protocol, entry)


def test_dqn_entry_lists_every_argument_in_signature_order(tmp_path: Path) -> None:
    settings = _settings(tmp_path, BASE, "dqn")
    assert [s.describe() for s in settings] == DQN_LISTING
    by_name = {s.name: s for s in settings}
    assert by_name["gamma"] == Setting("gamma", 0.99, "default", "SB3 default")
    assert by_name["buffer_size"] == Setting("buffer_size", 1000, "protocol")
    assert [s.name for s in settings if not s.is_default] == [
        "buffer_size",
        "learning_starts",
        "policy_kwargs.net_arch",
        "policy_kwargs.activation_fn",
    ]


def test_ppo_entry_lists_every_argument_and_its_grid(tmp_path: Path) -> None:
    settings = _settings(tmp_path, BASE, "ppo")
    assert [s.describe() for s in settings] == PPO_LISTING
    assert settings[1] == Setting("learning_rate", [3e-4, 1e-3], "grid")


def test_pretrained_dqn_marks_fine_tune_defaults_and_the_es_network(tmp_path: Path) -> None:
    described = [s.describe() for s in _settings(tmp_path, ES_BASE, "es_dqn")]
    assert described[1:4] == [
        "learning_rate=0.0001 (SB3 default)",
        "buffer_size=1000",
        "learning_starts=0 (es_bench fine-tune default)",
    ]
    assert "exploration_initial_eps=0.05 (es_bench fine-tune default)" in described
    assert "exploration_final_eps=0.05 (es_bench fine-tune default)" in described
    assert "exploration_fraction=0.1 (SB3 default)" in described
    assert described[-8:] == [
        "policy_kwargs.net_arch=[16] (from ES entry 'es')",
        "policy_kwargs.activation_fn=Tanh (from ES entry 'es')",  # ESAlgo's default activation
        "n_envs=1 (es_bench default)",
        "pretrain.fine_tune_defaults=True (es_bench default)",
        "pretrain.prefill_steps=0 (es_bench default)",
        "pretrain.counts_toward_budget=True (es_bench default)",
        "pretrain.transfer.update_obs_stats=False (es_bench default)",
        "pretrain.transfer.mode=exact (es_bench default)",
    ]


def test_pretrained_dqn_without_fine_tune_defaults_gets_sb3_schedule(tmp_path: Path) -> None:
    text = ES_BASE.replace(
        "pretrain: {from: es, timesteps: 1000}",
        "pretrain: {from: es, timesteps: 1000, fine_tune_defaults: false, transfer: {mode: paper}}",
    )
    described = [s.describe() for s in _settings(tmp_path, text, "es_dqn")]
    assert "learning_starts=100 (SB3 default)" in described
    assert "exploration_initial_eps=1.0 (SB3 default)" in described
    assert "pretrain.fine_tune_defaults=False" in described
    assert described[-1] == "pretrain.transfer.mode=paper"


def test_es_entry_leaves_out_execution_settings(tmp_path: Path) -> None:
    settings = _settings(tmp_path, ES_BASE, "es")
    names = [s.name for s in settings]
    assert "sigma" in names and "fitness_shaping" in names and "momentum" in names
    assert not {"backend", "n_workers", "seed", "verbose", "device", "n_envs"} & set(names)
    assert Setting("fitness_shaping", "centered_rank", "default", "es_bench default") in settings


def test_policy_defaults_are_what_the_policy_builds(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(defaults, "_BUILT", {})  # build every policy here, not from the cache
    state = torch.random.get_rng_state()
    assert policy_defaults(DQN, "MlpPolicy") == {"net_arch": [64, 64], "activation_fn": torch.nn.ReLU}
    assert policy_defaults(DQN, "CnnPolicy")["net_arch"] == []
    assert policy_defaults(PPO, "MlpPolicy") == {
        "net_arch": {"pi": [64, 64], "vf": [64, 64]},
        "activation_fn": torch.nn.Tanh,
    }
    assert policy_defaults(ESAlgo, "CnnPolicy") == {"net_arch": [], "activation_fn": torch.nn.Tanh}
    assert torch.equal(torch.random.get_rng_state(), state)  # building them drew no random numbers


def test_list_settings_of_a_bare_class() -> None:
    settings = list_settings(DQN, {"gamma": 0.9}, "CnnPolicy")
    assert settings[5] == Setting("gamma", 0.9, "protocol")
    assert settings[-2:] == [
        Setting("policy_kwargs.net_arch", [], "default", "SB3 default"),
        Setting("policy_kwargs.activation_fn", "ReLU", "default", "SB3 default"),
    ]


def test_wrap_settings_never_splits_a_setting() -> None:
    settings = [Setting(f"name_{i}", 0.99, "default", "SB3 default") for i in range(12)]
    lines = wrap_settings(settings, width=60, indent="  ")
    assert all(len(line) <= 60 and line.startswith("  ") for line in lines)
    items = ", ".join(line.strip() for line in lines).replace(",,", ",").split(", ")
    assert items == [s.describe() for s in settings]


def test_validate_prints_the_listing(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["validate", str(write(tmp_path, BASE))]) == 0
    out = capsys.readouterr().out
    assert "  dqn: DQN, 1 grid point(s) x 2 seed(s); 17 of 21 settings are defaults (marked)" in out
    assert "  ppo: PPO, 2 grid point(s) x 2 seed(s); 16 of 21 settings are defaults (marked)" in out
    printed = " ".join(out.split())
    for item in DQN_LISTING + PPO_LISTING:
        assert item in printed
    assert "gamma=0.99 (SB3 default)" in out  # never split across lines


@pytest.mark.parametrize(
    "path", sorted(str(p.relative_to(REPO)) for p in (REPO / "protocols").glob("*/*.yaml"))
)
def test_every_shipped_protocol_validates(path: str, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["validate", str(REPO / path)]) == 0
    assert "settings are defaults (marked)" in capsys.readouterr().out


def test_paper_flappy_sets_every_dqn_argument(capsys: pytest.CaptureFixture[str]) -> None:
    protocol = load_protocol(REPO / "protocols/paper/flappy.yaml").protocol
    for name, entry in protocol.algorithms.items():
        if entry.algo == "DQN":
            defaults = [s.describe() for s in entry_settings(protocol, name) if s.is_default]
            assert defaults == [], f"{name} leaves {defaults} to defaults"
    modes = {n: e.pretrain.transfer.get("mode") for n, e in protocol.algorithms.items() if e.pretrain}
    assert modes == {"es_dqn_paper": "paper", "es_dqn": "exact"}


@pytest.mark.parametrize(
    ("protocol", "store"),
    [
        ("protocols/leaderboard/mujoco.yaml", "leaderboards/stores/lb-mujoco-hopper"),
        ("protocols/leaderboard/halfcheetah.yaml", "leaderboards/stores/lb-mujoco-halfcheetah"),
        ("protocols/leaderboard/walker2d.yaml", "leaderboards/stores/lb-mujoco-walker2d"),
        ("protocols/leaderboard/breakout.yaml", "leaderboards/stores/lb-breakout"),
        ("protocols/leaderboard/breakout_ram.yaml", "leaderboards/stores/lb-breakout-ram"),
    ],
)
def test_shipped_protocols_keep_the_run_ids_of_their_stores(protocol: str, store: str) -> None:
    loaded = load_protocol(REPO / protocol)
    ids = {s.run_id for s in expand(loaded.protocol, resolve_thresholds(loaded.protocol))}
    with Store(REPO / store) as st:
        assert ids == {r.run_id for r in st.runs()}


TINY_DQN = """\
name: tiny-defaults
env: {id: CartPole-v1}
seeds: [0]
budget: {timesteps: 200}
eval: {every_steps: 200, episodes: 1, at_start: false}
threshold: {fraction: 0.25, reference: {random: 20, optimal: 500}}
algorithms:
  dqn:
    algo: DQN
    hyperparams: {learning_starts: 50, buffer_size: 500}
    policy_kwargs: {net_arch: [8]}
"""


def test_the_listing_is_stored_beside_the_protocol_and_not_in_run_ids(tmp_path: Path) -> None:
    path = write(tmp_path, TINY_DQN)
    out = tmp_path / "run"
    result = run_protocol(path, out=out, progress=False)
    loaded = load_protocol(path)
    specs = expand(loaded.protocol, resolve_thresholds(loaded.protocol))
    with Store(out) as store:
        stored = store.protocol_config()[RESOLVED_DEFAULTS_KEY]
        assert stored == json.loads(json.dumps(settings_json(loaded.protocol)))
        assert {"name": "gamma", "value": 0.99, "source": "default", "origin": "SB3 default"} in stored["dqn"]
        runs = store.runs()
        assert [r.run_id for r in runs] == [s.run_id for s in specs]  # ids from the run configs alone
        assert all(r.status == "finished" and RESOLVED_DEFAULTS_KEY not in r.config for r in runs)
    assert len(result.outcomes) == 1
    again = run_protocol(path, out=out, progress=False)  # same protocol hash: nothing to redo
    assert again.skipped == again.total == 1 and not again.outcomes
