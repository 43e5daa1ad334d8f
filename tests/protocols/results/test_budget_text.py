"""budget_text: a configuration's budget, with the grid point's budget/pretrain overrides."""

from es_bench.protocols.results.loading import budget_text

PROTOCOL = {
    "budget": {"timesteps": 1_000_000},
    "algorithms": {"es_dqn": {"pretrain": {"timesteps": 200_000, "counts_toward_budget": False}}},
}


def test_the_entry_budget_without_a_grid_point() -> None:
    assert budget_text(PROTOCOL, "es_dqn") == "1,000,000 steps (plus ES pretraining 200,000 steps)"


def test_a_grid_point_overrides_the_pretraining_and_the_budget() -> None:
    point = {"pretrain.timesteps": 1_000_000, "budget.timesteps": 500_000}
    assert budget_text(PROTOCOL, "es_dqn", point) == "500,000 steps (plus ES pretraining 1,000,000 steps)"


def test_other_grid_keys_change_nothing() -> None:
    point = {"hyperparams.learning_rate": 0.001}
    assert budget_text(PROTOCOL, "es_dqn", point) == budget_text(PROTOCOL, "es_dqn")
