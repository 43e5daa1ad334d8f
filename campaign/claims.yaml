# The paper's claims and how es_bench tests each one. Graded by `es-bench claims`:
#
#   es-bench claims campaign/claims.yaml --out campaign/FINDINGS.md
#
# run_dir paths are relative to the repository root. `a`/`b` are configuration labels as the
# tables print them (entry, or entry[key=value] for a grid point), entry names for
# hyper_sensitive. The tests and the verdicts are defined in docs/reports.md ("Claims files").
title: "Findings: the paper's claims re-tested"
rule: |
  **Grading rule** (written before the runs). A claim is **testable** only where both sides
  reached the threshold (25% of optimal unless the row says otherwise) in more than half of
  their seeds within the budget, or, for final-return claims, where both curves flattened (the
  seed-median return moved by less than 5% of optimal over the last half of the evaluations,
  above the trivial return); otherwise it is **not testable at this budget**, with the measured
  cost of a budget that would test it where the row names one, or **not yet run** where its
  runs are still pending in the store. A threshold at or below the trivial return (what
  standing still or never acting earns, marked `⚠ ≤ trivial` in the tables) tests nothing:
  such a claim is **not testable at this threshold** and is given a higher fraction (Hopper:
  50%, return 1250). A testable claim is **confirmed** when the 95% interval
  of its effect lies on the claim's side of "no difference" (P(sooner) or P(higher) with a
  Newcombe interval above 0.5; for seed sensitivity, a Brown–Forsythe test at the 5% level and
  the larger interquartile range on the claimed side), **refuted** when it lies on the other
  side, and **inconclusive** otherwise. A claim that something does not help is "no effect
  detected" when the interval includes no difference (weaker than confirmed). Times are
  compared at the two sides' common horizon; env steps come first, training seconds second
  (seconds depend on the machine: the evidence column says when runs shared a core). Added
  2026-12-24, when the campaign's sessions began to land on a second kind of machine (AMD EPYC
  beside the Intel Xeon of the earlier sessions) and before any graded row mixed the two:
  seconds are compared only between runs on one CPU; a claim graded in seconds whose runs ran
  on several, or one where a seconds budget stopped a side's runs (the same seconds buy more env
  steps on a faster CPU), is **not testable on mixed machines**.

claims:
  - id: flappy-es-sooner-than-tuned-dqn
    paper: ES reaches 25% of optimal on Flappy Bird faster (wall-clock) than DQN (tuned DQN)
    test: sooner
    run_dir: campaign/stores/paper-flappy
    a: es[sigma=0.05]
    b: dqn_tuned
    clock: seconds
  - id: flappy-es-sooner-than-paper-dqn
    paper: ES reaches 25% of optimal on Flappy Bird faster (wall-clock) than DQN (the paper's DQN)
    test: sooner
    run_dir: campaign/stores/paper-flappy
    a: es[sigma=0.05]
    b: dqn_paper
    clock: seconds
  - id: flappy-pretraining-speeds-up-dqn-short
    paper: ES pretraining speeds up DQN on Flappy Bird (ES time charged; 200k-step ES phase, exact transfer)
    test: sooner
    run_dir: campaign/stores/paper-flappy
    a: es_dqn[pretrain.timesteps=200000]
    b: dqn_tuned
  - id: flappy-pretraining-speeds-up-dqn-plateau
    paper: ES pretraining speeds up DQN on Flappy Bird (ES time charged; 1M-step ES phase, exact transfer)
    test: sooner
    run_dir: campaign/stores/paper-flappy
    a: es_dqn[pretrain.timesteps=1000000]
    b: dqn_tuned
  - id: flappy-pretraining-speeds-up-paper-dqn
    paper: ES pretraining speeds up DQN on Flappy Bird (the paper's DQN and transfer, 200k-step ES phase)
    test: sooner
    run_dir: campaign/stores/paper-flappy
    a: es_dqn_paper[pretrain.timesteps=200000]
    b: dqn_paper
  - id: flappy-dqn-higher-final
    paper: DQN eventually reaches a higher final return than ES on Flappy Bird
    test: higher_final
    run_dir: campaign/stores/paper-flappy
    a: dqn_tuned
    b: es[sigma=0.05]
  - id: flappy-dqn-hyper-sensitive
    paper: DQN is more sensitive to hyperparameters than ES (Flappy Bird; 3x3 grids, 300k steps)
    test: hyper_sensitive
    run_dir: campaign/stores/flappy-tuning
    a: dqn
    b: es
  - id: flappy-dqn-seed-sensitive
    paper: DQN is more sensitive to random seeds than ES on Flappy Bird
    test: seed_sensitive
    run_dir: campaign/stores/paper-flappy
    a: dqn_tuned
    b: es[sigma=0.05]
  - id: breakout-dqn-beats-es
    paper: DQN outperforms ES on Breakout (pixels; about 30 against ES's plateau)
    test: higher_final
    run_dir: campaign/stores/breakout
    a: dqn_zoo
    b: es
    needed_timesteps: 10_000_000
    note: The paper trains 10M env steps; protocols/campaign/breakout.yaml runs 2M (3 seeds), rl-zoo's Atari DQN. At 10M, DQN would cost about 45 CPU h per seed here (16.5 CPU ms per env step once it learns).
  - id: breakout-es-plateau-pixels
    paper: ES plateaus near 1.5 on Breakout (pixels)
    test: plateau
    run_dir: campaign/stores/breakout
    a: es
    value: 1.5
    needed_timesteps: 25_000_000
    note: The store runs 2M env steps (3 seeds); the paper's ~25M (500 generations) would cost about 18 CPU h per seed here.
  - id: breakout-es-plateau-ram
    paper: ES plateaus near 4 on Breakout (RAM)
    test: plateau
    run_dir: campaign/stores/breakout-ram-served
    a: es
    value: 4
    needed_timesteps: 25_000_000
    note: "protocols/campaign/breakout_ram_served.yaml: 5M env steps (3 seeds), the env serving each ball (auto_serve: FIRE while no ball is in play); the paper's ~25M (500 generations) would cost about 3.2 CPU h per seed here (protocols/campaign/breakout_ram_served_es_25m.yaml, store campaign/stores/breakout-ram-served-es-25m, started 2026-12-25, 1 of 3 runs finished: seed 0 ended at 1.70 after 25,005,344 env steps, best evaluation 3.2, 3.1 CPU h; ES ran at 0.45-0.47 CPU ms per env step in this store, 2,236-2,386 CPU s per 5M-step run; every seed's evaluations stayed between 0.0 and 3.2, about 120 generations per run, while the random policy earns 1.1). Moved 2026-12-25 from campaign/stores/breakout-ram (protocols/campaign/breakout_ram.yaml, the game not served), before any run of the served store (two earlier served versions, FIRE at the step after a lost life and then at the first 2 steps of each life, were stopped unfinished after 20 and 50 minutes and their stores deleted, because games were still left unserved: the reset's FIRE frame is lost to sticky actions a quarter of the time, and the game sometimes takes FIRE only at the third step): there es made only 3 generations in 5M env steps (1.6M-2.2M each, as candidates that never press FIRE after losing a life play to the 10,000-step cap) and ended at 1.5, 2.2, 1.2 (IQM 1.63 [1.2, 2.2]); the rule read that flat curve as a plateau and graded the row refuted, but 3 updates cannot test a plateau."
  - id: breakout-pretraining-no-help
    paper: ES pretraining brings little to no benefit to DQN on Breakout
    test: sooner
    run_dir: campaign/stores/breakout
    a: es_dqn
    b: dqn_zoo
    expect: no_effect
    note: "protocols/campaign/breakout.yaml: 500k ES steps (charged) then rl-zoo's Atari DQN, unchanged, to 2M env steps in all, exact transfer, 3 seeds; about 51 CPU h for the store (es_dqn 20, dqn_zoo 26: DQN costs 16.5 CPU ms per env step once it learns). The paper's 10M steps would cost about 45 CPU h per DQN seed."
  - id: breakout-ram-pretraining-no-help
    paper: ES pretraining brings little to no benefit to DQN on Breakout (RAM)
    test: sooner
    run_dir: campaign/stores/breakout-ram-served
    a: es_dqn
    b: dqn_zoo
    expect: no_effect
    note: "protocols/campaign/breakout_ram_served.yaml: 1.25M ES steps (charged) then rl-zoo's Atari DQN on an MLP, to 5M env steps in all, exact transfer, 3 seeds, the env serving each ball (auto_serve); 13.3 CPU h of training for the store, measured. The affordable place to test the pretraining claim on Breakout. Moved 2026-12-25 from campaign/stores/breakout-ram (the game not served), where es_dqn's ES phase would have been a single generation of about 1.9M env steps; no DQN run of either store had finished."
  - id: halfcheetah-ppo-sooner
    paper: PPO reaches the threshold about 20x faster than ES on HalfCheetah
    test: sooner
    run_dir: campaign/stores/mujoco-halfcheetah
    a: ppo_zoo
    b: es
    clock: seconds
    needed_timesteps: 1_000_000
    note: Only the direction is tested, not the factor; the paper's PPO ran Brax on an accelerator. PPO is rl-zoo's tuned HalfCheetah-v3 PPO.
  - id: hopper-ppo-unstable
    paper: PPO is inconsistent across seeds on Hopper, ES more stable
    test: seed_sensitive
    fraction: 0.5                  # Hopper's 25% (625) is below the 998.8 of standing still
    run_dir: campaign/stores/mujoco-hopper
    a: ppo_zoo
    b: es
    needed_timesteps: 6_550_000    # the paper's own Hopper budget (protocols/paper/mujoco.yaml)
    note: "Every Hopper entry had 1M env steps. rl-baselines3-zoo's own PPO settings, run with zoo's scripts on Hopper-v3 over 5 seeds, show the same curve (near 1000, down below 100, back to 1000: DLR-RM/rl-baselines3-zoo issue #376)."
  - id: walker-ppo-unstable
    paper: PPO is inconsistent across seeds on Walker2d, ES more stable
    test: seed_sensitive
    run_dir: campaign/stores/mujoco-walker2d
    a: ppo_zoo
    b: es
    needed_timesteps: 1_000_000
  - id: halfcheetah-es-stable
    paper: ES is more stable across seeds than PPO on MuJoCo (HalfCheetah)
    test: seed_sensitive
    run_dir: campaign/stores/mujoco-halfcheetah
    a: ppo_zoo
    b: es
    needed_timesteps: 1_000_000
  - id: hopper-pretraining-no-help-ppo
    paper: ES pretraining does not improve PPO's training speed (Hopper)
    test: sooner
    fraction: 0.5                  # Hopper's 25% (625) is below the 998.8 of standing still
    run_dir: campaign/stores/mujoco-hopper
    a: es_ppo
    b: ppo_zoo_es_net
    expect: no_effect
    needed_timesteps: 6_550_000    # the paper's own Hopper budget (protocols/paper/mujoco.yaml)
    note: "es_ppo (500k ES steps, charged, then rl-zoo's Hopper PPO on the ES network) against the same PPO without the ES phase. Both stood still (returns near the 998.8 that standing still earns) in all 5 seeds of 1M env steps."
  # Rows 19-20 were added after rows 3-4 were graded: at 25% the ES->DQN runs often cross
  # inside their ES phase (their crossing is then es's own, step for step), so rows 3-4 partly
  # time ES alone. The paper's words are "reaching higher rewards faster than DRL-only
  # approaches": 50% of optimal is crossed after the transfer in most seeds.
  - id: flappy-pretraining-higher-rewards-short
    paper: ES pretraining makes DQN reach higher rewards sooner on Flappy Bird (ES time charged; 200k-step ES phase, exact transfer)
    test: sooner
    fraction: 0.5
    run_dir: campaign/stores/paper-flappy
    a: es_dqn[pretrain.timesteps=200000]
    b: dqn_tuned
    note: Added after rows 3-4 were graded (see claims.yaml), at 50% of optimal.
  - id: flappy-pretraining-higher-rewards-plateau
    paper: ES pretraining makes DQN reach higher rewards sooner on Flappy Bird (ES time charged; 1M-step ES phase, exact transfer)
    test: sooner
    fraction: 0.5
    run_dir: campaign/stores/paper-flappy
    a: es_dqn[pretrain.timesteps=1000000]
    b: dqn_tuned
    note: Added after rows 3-4 were graded (see claims.yaml), at 50% of optimal.
  # Rows 21-22 were added on 2026-12-25, when the Walker2d and HalfCheetah stores had every
  # es_ppo run and 2 (Walker2d) and 3 (HalfCheetah) of their 5 ppo_zoo_es_net runs: the paper's
  # pretraining takeaway is about MuJoCo as a whole ("Pretraining with ES does not improve PPO's
  # training speed"), and these stores run the same pair as Hopper's row 18.
  - id: walker-pretraining-no-help-ppo
    paper: ES pretraining does not improve PPO's training speed (Walker2d)
    test: sooner
    run_dir: campaign/stores/mujoco-walker2d
    a: es_ppo
    b: ppo_zoo_es_net
    expect: no_effect
    needed_timesteps: 1_000_000
    note: "es_ppo (500k ES steps, charged, then rl-zoo's Walker2d PPO on the ES network) against the same PPO and network without the ES phase. Added 2026-12-25, after 2 of the 5 ppo_zoo_es_net runs had been seen."
  - id: halfcheetah-pretraining-no-help-ppo
    paper: ES pretraining does not improve PPO's training speed (HalfCheetah)
    test: sooner
    run_dir: campaign/stores/mujoco-halfcheetah
    a: es_ppo
    b: ppo_zoo_es_net
    expect: no_effect
    needed_timesteps: 1_000_000
    note: "es_ppo (500k ES steps, charged, then rl-zoo's HalfCheetah PPO on the ES network) against the same PPO and network without the ES phase. Added 2026-12-25, after 3 of the 5 ppo_zoo_es_net runs had been seen."
