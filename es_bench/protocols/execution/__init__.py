"""Running a study: the runner, one run, the executors, and what a run measures about itself.

``runner`` (run or resume a protocol in a run directory, with its lock), ``single_run`` (build,
train with scheduled evaluations, record one run), ``executors`` (local: in-process or a pool
of processes) and ``ray_executor`` (Ray tasks, the driver the only writer), ``policy_evaluation``
(the periodic evaluation of the policy being trained and its timer), ``clock`` (pausable
training wall and CPU seconds), ``threads`` (a run process's thread limits), ``progress``
(progress bars), ``provenance`` (commit, machine, packages of a session), ``worker_pool`` (the
process pool whose dead workers fail only their own run), ``faults`` (heartbeat, stall
watchdog, retries), ``checkpoints`` (mid-run checkpoints and resume) and ``obs_guard`` (the
NaN/inf observation guard of SB3 runs).
"""
