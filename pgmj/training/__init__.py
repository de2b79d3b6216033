"""Training runs and what they write: the run's configuration (`config`), the training loop (`loop`: B seeds
together, one seed is B = 1), policy files (`policy_io`), run files (`run_files`, `files`),
greedy evaluation, statistics, progress, the process pool (`pool`), and the ``pgmj train`` and
``pgmj compare`` commands (`train_command`, `compare`)."""
