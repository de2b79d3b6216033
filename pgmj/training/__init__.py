"""Training runs and what they write: the run's configuration (`config`), the one-seed loop (`loop`) and
the lockstep engine (`lockstep`), policy files (`policy_io`), run files (`run_files`, `files`),
greedy evaluation, statistics, progress, the process pool (`pool`), and the ``pgmj train`` and
``pgmj compare`` commands (`train_command`, `compare`)."""
