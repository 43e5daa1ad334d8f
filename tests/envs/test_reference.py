"""Reference scores: every registered env has measured random and sourced optimal returns."""

import importlib.util
import json
import math
from importlib import resources
from pathlib import Path

import gymnasium as gym
import pytest

import es_bench
from es_bench.envs import reference_scores, threshold_return
from es_bench.envs.reference import all_reference_scores, measured_random
from es_bench.errors import ConfigError

WRAPPED = [
    "es_bench/Breakout-v0",
    "es_bench/BreakoutRAM-v0",
    "es_bench/HalfCheetah-v0",
    "es_bench/Hopper-v0",
    "es_bench/Walker2d-v0",
]
PAPER_MAX = {"es_bench/HalfCheetah-v0": 8000.0, "es_bench/Hopper-v0": 2500.0, "es_bench/Walker2d-v0": 5000.0}


def stored() -> dict:
    text = (resources.files("es_bench.envs") / "data" / "random_scores.json").read_text()
    return json.loads(text)


def registered_ids() -> list[str]:
    return sorted(
        k
        for k, s in gym.registry.items()
        if isinstance(s.entry_point, str) and s.entry_point.startswith("es_bench.")
    )


def test_every_registered_env_has_reference_scores():
    ids = registered_ids()
    assert set(WRAPPED) <= set(ids)
    assert [r.env_id for r in all_reference_scores()] == sorted(r.env_id for r in all_reference_scores())
    for env_id in ids:
        ref = reference_scores(env_id)
        assert math.isfinite(ref.random), (env_id, ref.random_source)
        assert math.isfinite(ref.optimal) and ref.optimal > ref.random
        assert ref.random_source and ref.optimal_source


@pytest.mark.parametrize("env_id", WRAPPED)
def test_random_scores_are_measured_by_the_script(env_id):
    entry = stored()["envs"][env_id]
    assert entry["episodes"] >= 20 and {"seed", "es_bench_version", "std", "sem"} <= set(entry)
    ref = reference_scores(env_id)
    assert ref.random == entry["mean"]
    assert "scripts/measure_random_scores.py" in ref.random_source
    assert f"{entry['episodes']} episodes" in ref.random_source


def test_optimal_scores():
    for env_id, value in PAPER_MAX.items():
        assert reference_scores(env_id).optimal == value
        assert "max" in reference_scores(env_id).optimal_source
    for env_id in ("es_bench/Breakout-v0", "es_bench/BreakoutRAM-v0"):
        ref = reference_scores(env_id)
        assert ref.optimal == 30.5 and "human" in ref.optimal_source


def test_sources_cite_the_study_or_the_code_never_design_notes():
    for ref in all_reference_scores():
        assert "DESIGN" not in ref.random_source + ref.optimal_source, ref.env_id
    for env_id in PAPER_MAX:
        assert "Evolution Strategies for Deep RL pretraining" in reference_scores(env_id).optimal_source


def test_threshold_is_random_plus_fraction_of_the_gap():
    ref = reference_scores("es_bench/Hopper-v0")
    assert threshold_return("es_bench/Hopper-v0", 0.25) == pytest.approx(
        ref.random + 0.25 * (2500.0 - ref.random)
    )
    assert reference_scores("es_bench:es_bench/Hopper-v0") == ref


def test_unknown_env_is_a_config_error():
    with pytest.raises(ConfigError, match="no reference scores for env 'Pong-v5'"):
        reference_scores("Pong-v5")
    assert math.isnan(measured_random("Pong-v5")[0])


def test_the_script_measures_and_merges(tmp_path):
    path = Path(__file__).resolve().parents[2] / "scripts" / "measure_random_scores.py"
    spec = importlib.util.spec_from_file_location("measure_random_scores", path)
    script = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(script)
    out = tmp_path / "scores.json"
    out.write_text(json.dumps({"envs": {"Other-v0": {"mean": 1.0}}}))
    assert script.main(["--env", "es_bench/Hopper-v0", "--episodes", "2", "--output", str(out)]) == 0
    data = json.loads(out.read_text())
    entry = data["envs"]["es_bench/Hopper-v0"]
    assert entry["episodes"] == 2 and entry["seed"] == 0
    assert entry["es_bench_version"] == data["es_bench_version"] == es_bench.__version__
    assert data["envs"]["Other-v0"] == {"mean": 1.0}  # other entries are kept
    again = script.measure("es_bench/Hopper-v0", 2, 0)
    assert again["mean"] == entry["mean"]  # reproducible


def trivial_stored() -> dict:
    text = (resources.files("es_bench.envs") / "data" / "trivial_scores.json").read_text()
    return json.loads(text)


def test_every_env_has_a_trivial_return():
    for env_id in registered_ids():
        ref = reference_scores(env_id)
        assert math.isfinite(ref.trivial), (env_id, ref.trivial_source)
        assert ref.trivial < ref.optimal and ref.trivial_source


def test_flappy_never_flap_is_computed_exactly():
    from es_bench.envs.flappy.reference import never_flap_return

    ref = reference_scores("FlappyBird-v0")
    # the bird falls for 8 steps (+0.1 each) and dies on the 9th (-1), before any pipe
    assert ref.trivial == never_flap_return() == -0.2
    assert "computed: never flap" in ref.trivial_source
    assert never_flap_return(reward_scheme="original") == -1.8  # 32 frames alive x 0.1 - 5
    env = gym.make("FlappyBird-v0")
    for seed in range(5):  # the same on every seed: no pipe reaches the falling bird
        env.reset(seed=seed)
        total, done = 0.0, False
        while not done:
            _, reward, terminated, truncated, _ = env.step(0)
            total += float(reward)
            done = terminated or truncated
        assert round(total, 6) == ref.trivial
    env.close()
    assert trivial_stored()["envs"]["FlappyBird-v0"]["mean"] == pytest.approx(ref.trivial)  # measured too


def test_breakout_trivial_is_its_random_policy():
    for env_id in ("es_bench/Breakout-v0", "es_bench/BreakoutRAM-v0"):
        ref = reference_scores(env_id)
        assert ref.trivial == ref.random and "uniform random policy" in ref.trivial_source


@pytest.mark.parametrize("env_id", ["es_bench/HalfCheetah-v0", "es_bench/Hopper-v0", "es_bench/Walker2d-v0"])
def test_mujoco_trivial_returns_are_measured_by_the_script(env_id):
    entry = trivial_stored()["envs"][env_id]
    assert entry["episodes"] >= 10 and {"seed", "es_bench_version", "policy"} <= set(entry)
    ref = reference_scores(env_id)
    assert ref.trivial == entry["mean"]
    assert "scripts/measure_random_scores.py --trivial" in ref.trivial_source
    assert entry["policy"] in ref.trivial_source


def test_standing_still_passes_hoppers_25_percent_not_walker2ds():
    """Why the tables mark trivial thresholds: Hopper's alive bonus alone passes its 25%."""
    hopper, walker = reference_scores("es_bench/Hopper-v0"), reference_scores("es_bench/Walker2d-v0")
    assert 990 < hopper.trivial < 1050 and 990 < walker.trivial < 1050  # ~1 per step, 1000 steps
    assert threshold_return("es_bench/Hopper-v0", 0.25) <= hopper.trivial  # 638.8 (paper: 625)
    assert 0.25 * hopper.optimal <= hopper.trivial
    assert threshold_return("es_bench/Walker2d-v0", 0.25) > walker.trivial  # 1251 (paper: 1250)
    assert threshold_return("es_bench/Walker2d-v0", 0.1) <= walker.trivial  # 501.6


def test_the_script_measures_trivial_policies(tmp_path):
    path = Path(__file__).resolve().parents[2] / "scripts" / "measure_random_scores.py"
    spec = importlib.util.spec_from_file_location("measure_random_scores", path)
    script = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(script)
    out = tmp_path / "trivial.json"
    assert script.main(["--trivial", "--env", "FlappyBird-v0", "--episodes", "3", "--output", str(out)]) == 0
    entry = json.loads(out.read_text())["envs"]["FlappyBird-v0"]
    assert entry["mean"] == pytest.approx(-0.2) and entry["mean_length"] == 9.0
    assert entry["policy"] == "never flap (action 0)"
    hopper = script.measure_trivial("es_bench/Hopper-v0", 1, 0)
    pd = "PD hold of the start pose (KP 2, KD 0.1)"
    assert set(hopper["candidates"]) == {"zero action", pd}
    # the zero action if it stands for every whole episode, else the PD hold
    chosen = "zero action" if hopper["candidates"]["zero action"]["full_episodes"] == 1.0 else pd
    assert hopper["policy"].startswith(chosen) and hopper["mean"] == hopper["candidates"][chosen]["mean"]
    with pytest.raises(SystemExit):  # Breakout's trivial policy is the random one: nothing to play
        script.main(["--trivial", "--env", "es_bench/Breakout-v0", "--output", str(out)])
