"""``report.md``: the study's numbers as tables, with its figures beside it."""

import json
import math
import re
from pathlib import Path

import numpy as np

from pgmj.study import findings, race_films, race_policies, race_transfer, summary
from pgmj.training import stats

# The seed paper's figures and the public references (docs/REFERENCE.md), keyed by the preset they describe:
# the paper's actor-critic is actor-critic:paper, its Monte-Carlo listing linear-reinforce:as-written.
PAPER_EPISODES = {("cartpole/balance_v0", "actor-critic", "paper"): "≈190 (paper); 322 (Keras example's log)",
                  ("cartpole/balance_v0", "linear-reinforce", "as-written"): "≈500 (paper's listing, on CartPole-v1)",
                  ("gym:CartPole-v0", "actor-critic", "paper"): "≈190 (paper); 322 (Keras example's log)",
                  ("gym:CartPole-v0", "linear-reinforce", "as-written"): "≈500 (paper's listing, on CartPole-v1)",
                  ("cartpole/balance", "actor-critic", "tuned"):
                      "for scale: 930 (PyTorch's actor_critic.py example, 1 seed)",
                  ("cartpole/balance", "reinforce", "baseline"): "for scale: < 1000 (PyTorch's reinforce.py example)"}


def _n(value, digits=1):
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "–"
    if isinstance(value, float) and math.isinf(value):
        return "none solved"
    if isinstance(value, float) and value == int(value):
        return str(int(value))
    return f"{value:.{digits}f}" if isinstance(value, float) else str(value)


def _ci(pair):
    mean, half = pair
    return f"{_n(mean)} ± {_n(half)}"


def _training(part):
    from pgmj.training.compare import format_greedy

    lines = ["## Episodes to solve",
             "",
             "Each run stops when its criterion is met: `paper` is running_reward > 195 (EMA α = 0.05 from 0)"
             " on 200-step episodes; `gym` is a mean over the last 100 episodes ≥ 475 on 500-step episodes."
             " The median's 95% CI is a bootstrap over seeds; an unsolved seed is censored at the episode cap,"
             " so a median or an end that takes one in reads \"> N\" (`pgmj.training.stats`)."
             " Greedy return: 20 greedy episodes of the final policy from fixed evaluation starts that no"
             " training episode used (`pgmj.training.evaluation`; every checkpoint's is in the run's evaluation.csv)."
             " Final return: mean over the last 10 training episodes. Both: mean ± Student-t 95% CI over seeds.",
             "",
             "| task | agent (preset) | criterion | median episodes to solve [95% CI] | solved | greedy return |"
             " final return (training) | median wall-clock to solve, solved seeds (s) | reference |",
             "|---|---|---|---|---|---|---|---|---|"]
    for row in part["rows"]:
        reference = PAPER_EPISODES.get((row["task"], row["agent"], row["preset"]), "")
        lines.append(f"| {row['task']} | {row['agent']} ({row['preset']}) | {row['criterion']} |"
                     f" {row['median_episodes_to_solve']} [{row['median_ci_low']}, {row['median_ci_high']}] |"
                     f" {row['solved']}/{row['seeds']} | {format_greedy(row)} |"
                     f" {_n(row['final_return'])} ± {_n(row['final_return_ci'])} |"
                     f" {_n(row['median_wall_time_to_solve'])} | {reference} |")
    for failure in part["failures"]:
        lines.append(f"| FAILED: {failure['folder']} | | | | | | {failure['error']} | | |")
    lines.append("")
    for task, figure in part["figures"].items():
        lines += [f"![learning curves on {task}]({figure})", ""]
    return lines


VALIDATION = "Validation: the models against their references"


def check_passed(check) -> bool:
    """A check passes when it ran, exited 0 and judged at least one goal, every one PASS (`pgmj.checks.goals`)."""
    verdicts = check.get("verdicts") or []
    return check["status"] == 0 and not check.get("error") and bool(verdicts) and all(v["passed"] for v in verdicts)


def _check_verdict(check) -> str:
    verdicts = check.get("verdicts") or []
    failed = sum(not v["passed"] for v in verdicts)
    if check.get("error"):
        return f"FAIL: it did not finish ({check['error']})"
    if not verdicts:
        return "FAIL: this check declares no goals, so nothing was judged"
    if failed:
        return f"FAIL: {failed} of {len(verdicts)} goals"
    if check["status"] != 0:
        return f"FAIL: every goal passed but it exited with status {check['status']}"
    return f"PASS: {len(verdicts)} of {len(verdicts)} goals"


def _validation(part):
    from pgmj.checks.goals import format_verdicts, from_json

    lines = [f"## {VALIDATION}", "",
             "Each check declares its goals in code (`GOALS` in `pgmj.checks.NAME`) and passes only when every"
             " goal does; the tables below are those verdicts, then the check's own output.", "",
             "| check | verdict |", "|---|---|"]
    lines += [f"| `pgmj validate {name}` | {_check_verdict(check)} |" for name, check in part.items()]
    lines.append("")
    for name, check in part.items():
        verdict = "PASS" if check_passed(check) else "FAIL"
        lines += [f"### `pgmj validate {name} {' '.join(check['argv'])}`: {verdict} ({check['seconds']:.0f} s)", "",
                  _check_verdict(check) + ".", ""]
        output = check["output"].strip()
        if check.get("verdicts"):
            table = format_verdicts(from_json(check["verdicts"]))
            lines += [table, ""]
            output = output.replace(table, "(the goal table above)")  # the check printed the same table
        if output:  # fenced: a check's own headings ("## Tyre") stay its text, not the report's outline
            lines += ["<details><summary>the check's output</summary>", "", "```text", output.replace("```", "` ` `"),
                      "```", "", "</details>", ""]
        for figure in check.get("figures", []):
            lines += [f"![{Path(figure).stem}]({figure})", ""]
    return lines


def _videos(part):
    lines = ["## Videos of the best policies", ""]
    for video in part:
        if "error" in video:
            lines.append(f"- {video['task']}: not made ({video['error']})")
            continue
        length, total = video["episode_lengths"][0], video["episode_returns"][0]
        filmed = video["filmed_steps"][0]
        shown = "the whole episode" if filmed == length else f"its first {filmed} steps"
        lines.append(f"- [{video['task']}: a {length}-step episode, return {_n(total)}]({video['link']})"
                     f" from `{video['run']}`: {shown}, {video['width']}×{video['height']} at {video['fps']:g} fps")
    gifs = [video for video in part if video.get("gif")]
    if gifs:
        lines += ["", " ".join(f"![{video['task']}, its first seconds]({video['gif']})" for video in gifs)]
    return lines + [""]


def _analogy(part):
    closed = part.get("closed_loop", {}).get("text")  # issue 22 item 5 (pgmj.study.closed_loop)
    return ["## The analogy, measured", "", part["text"], "", "The impulse responses are plotted under the analogy's"
            " finding.", "", *(["### The closed-loop check", "", closed, ""] if closed else [])]


def _dropped(row) -> str:
    return f" ({row['dropped']} dropped: unsolved source)" if row.get("dropped") else ""


def _lane(kwargs) -> str:
    """A lane's task_kwargs as words ("track_pinch 0.25"), not a dict's repr."""
    return " ".join(f"{key} {value:g}" if isinstance(value, float) else f"{key} {value}" for key, value in kwargs.items()) \
        if isinstance(kwargs, dict) else str(kwargs)


def _controls(controls) -> list[str]:
    """The reference policies' table (`pgmj.study.controls`)."""
    if not controls:
        return []
    from pgmj.study.controls import TRAINING_LANES

    lines = ["", "### The controls", "",
             "What simple rules score on the same lane (`pgmj.study.controls`): episodes keeping the lane (return"
             f" ≥ {findings.KEEP_LANE:.0f} of 500) with a Wilson 95% CI; k tuned per speed on the lanes"
             f" {', '.join(_lane(lane) for lane in TRAINING_LANES)}, not the one evaluated.", "",
             "| speed (m/s) | policy | episodes keeping the lane [Wilson 95% CI] | mean return |", "|---|---|---|---|"]
    for row in controls:
        low, high = stats.wilson_ci(row["kept"], row["episodes"])
        lines.append(f"| {row['speed']:g} | {findings.control_name(row)} | {row['kept']}/{row['episodes']}"
                     f" [{100 * low:.0f}%, {100 * high:.0f}%] | {np.mean(row['returns']):.1f} |")
    return lines


def _transfer(zero_shot, part, controls=()):
    from pgmj.study.transfer import state_scale
    from pgmj.tasks.f1tenth import Lane

    scale = state_scale(Lane(random=0), "limits")
    lines = ["## Transfer from cart-pole to car", "",
             "The lane state (e_y, ė_y, e_ψ, ė_ψ) is shown to a cart-pole policy as (x, ẋ, θ, θ̇), scaled so that"
             f" the termination limits coincide (`limits`: ×{scale[0]:.3g} on e_y and ė_y, ×{scale[2]:.3g} on e_ψ"
             " and ė_ψ) or unscaled (`identity`), and the negative control `flipped` (`limits` with every sign reversed),"
             " declared with the speeds before the run; push left/right is steer left/right (`pgmj.study.transfer`).",
             "",
             "### Zero-shot (greedy): seeds keeping the lane, and the mean return",
             "",
             f"A seed keeps the lane when its policy's greedy mean return is ≥ {findings.KEEP_LANE:.0f} of 500; the"
             " count has a Wilson 95% CI and takes only the seeds whose cart-pole run solved its own task (the"
             " mean return takes every seed). The per-seed returns are bimodal (a policy keeps the lane or leaves it"
             " early), so the mean ± Student-t 95% CI beside it is for reference only.",
             "",
             "| source → target | agent | speed (m/s) | view | seeds keeping the lane [Wilson 95% CI] | per-seed returns |"
             " mean return ± t-CI | the policy's own final return |",
             "|---|---|---|---|---|---|---|---|"]
    for row in zero_shot:
        per_seed = " ".join(f"{r:.0f}" for r in row.get("per_seed") or []) or "–"
        lines.append(f"| {row['source']} → {row['target']} | {row['agent']} | {row.get('speed', 2.0):g} | {row['scale']} |"
                     f" {findings.kept_text(row.get('per_seed'))}{_dropped(row)} | {per_seed} |"
                     f" {_n(row['return'])} ± {_n(row['ci'])} | {_n(row['source_return'])} |")
    for speed, scale in sorted({(row.get("speed", 2.0), row["scale"]) for row in zero_shot}):
        per_seed = [r for row in zero_shot if (row.get("speed", 2.0), row["scale"]) == (speed, scale)
                    for r in row.get("per_seed") or []]
        if per_seed:
            lines += ["", f"Zero-shot at {speed:g} m/s through the `{scale}` view, {findings.kept_text(per_seed)} of"
                      " every agent together kept the lane without a single episode on the car."]
    lines += _controls(controls)
    lines += ["", f"### {findings.finetune_heading(part)}", "",
              "Episodes to solve under the gym criterion are at least 100, since it averages the last 100"
              " returns: 100 means solved from the first episode on.", "",
              "| agent | start | seeds | return, first 10 episodes | return, last 10 episodes | greedy return |"
              " greedy: seeds keeping the lane [Wilson 95% CI] | median episodes to solve (gym) [95% CI] | solved |",
              "|---|---|---|---|---|---|---|---|---|"]
    for row in part["rows"]:
        lines.append(f"| {row['agent']} | {row['start']} | {row['seeds']} | {_ci(row['first10'])} |"
                     f" {_ci(row['last10'])} | {_ci(row.get('greedy', (None, None)))} |"
                     f" {findings.kept_text(row.get('greedy_per_seed'))} |"
                     f" {row['median_episodes_to_solve']} | {row['solved']}/{row['seeds']} |")
    for failure in part["failures"]:
        lines.append(f"| FAILED: {failure['folder']} | {failure['error']} | | | | | | | |")
    lines += ["", findings.verdict(part["rows"]), ""]
    if part["figure"]:
        lines += [f"![transfer curves]({part['figure']})", ""]
    return lines


def _plan(budget, seeds: int, quick: bool) -> list[str]:
    """What this budget trained (task, criterion, agents), what it left out and why, and which figures its seed
    count is too small to quote."""
    plan = budget.plan if getattr(budget, "plan", None) is not None else None
    lines = []
    if plan is not None:
        lines += ["Trained: " + "; ".join(f"`{task}` ({criterion} criterion): {', '.join(agents)}"
                                           for task, criterion, agents in plan) + "."]
    left_out = {}
    for task, agent, why in getattr(budget, "left_out", ()):
        left_out.setdefault((task, why), []).append(agent)
    for (task, why), agents in left_out.items():
        lines += [f"Left out of this plan: {', '.join(agents)} on `{task}`: {why}."]
    every = getattr(budget, "checkpoint_every", None)
    if every is not None and every >= max(budget.episodes.values()):
        lines += ["One checkpoint per run, its last, greedily evaluated (evaluation.csv)."]
    elif every is not None:
        lines += [f"Checkpoints, each with its greedy evaluation, every {every} episodes (evaluation.csv)."]
    if getattr(budget, "race_seeds", 0):
        from pgmj.study.plan import RACE_WORLD_LABELS

        worlds = ", ".join(RACE_WORLD_LABELS[w] for w in getattr(budget, "race_worlds", ("mujoco",)))
        lines += [f"Race policies: {findings.counted(budget.race_seeds, 'seed')} of `ppo:race` a world ({worlds}) on"
                  f" the train tracks, {budget.race_episodes:,} episodes each, the policy kept every"
                  f" {budget.race_checkpoint_every:,} episodes and chosen on the train tracks; judged on"
                  f" {len(race_policies.held_out_tracks(budget))} held-out tracks ×"
                  f" {len(race_policies.evaluation_starts(budget))} starts (MuJoCo), and every world on every world"
                  f" from {findings.counted(budget.race_cross_starts, 'start')}."]
        if getattr(budget, "race_finetune_seeds", 0):
            lines += [f"Race fine-tuning: {findings.counted(budget.race_finetune_seeds, 'seed')} of cart-pole PPO"
                      f" fine-tuned and as many from scratch, {budget.race_finetune_episodes:,} episodes each."]
    if quick or seeds < 10:
        lines += [f"Too small-sample to quote: with {seeds} seeds per row, every 95% CI here (the bootstrap CI"
                  " of the median episodes to solve, the Student-t CIs of the greedy and final returns, the"
                  " zero-shot and fine-tuning returns) and every transfer mean and verdict rest on"
                  f" {seeds} runs each; read them as a smoke test of the pipeline, not as results. The solved"
                  " counts and the per-seed episodes in the run folders are what this budget measures."]
    return [" ".join(lines), ""] if lines else []


def train_command(config, folder) -> str:
    """The `pgmj train` command line that makes `config`'s run in `folder` (the flags the study's jobs set)."""
    flags = [f"--task {config.task}", f"--agent {config.agent}:{config.preset}", f"--seed {config.seed}",
             f"--episodes {config.episodes}", f"--criterion {config.criterion}"]
    flags += ["--until-solved"] if config.until_solved else []
    flags += [f"--env-wrapper {config.env_wrapper}"] if config.env_wrapper else []
    flags += [f"--task-kwargs '{json.dumps(config.task_kwargs)}'"] if config.task_kwargs else []
    flags += [f"--init-from {config.init_from}"] if config.init_from else []
    flags += ["--keep-policies"] if config.keep_policies else []
    flags += [f"--checkpoint-every {config.checkpoint_every}", f"--out {folder}"]
    return "pgmj train " + " ".join(flags)


def seed_ranges(seeds) -> str:
    """Seeds as ranges: [0, 1, 2, 5] -> "0–2, 5"."""
    parts = []
    for seed in sorted(set(seeds)):
        if parts and seed == parts[-1][1] + 1:
            parts[-1][1] = seed
        else:
            parts.append([seed, seed])
    return ", ".join(str(a) if a == b else f"{a}–{b}" for a, b in parts)


def _run_folders(out, budget, seeds) -> list[str]:
    """One row a (task, agent) and kind: where its runs live under OUT, their seeds (those the study ran), and the
    `pgmj train` command that remakes one alone (the study's own runs train seeds in lockstep, which gives the
    same metrics: `pgmj.training.lockstep`), made from the study's own jobs."""
    from pgmj.study import seeds as seed_rows
    from pgmj.study.plan import race_finetune_jobs, training_jobs, transfer_jobs

    ran = {}
    for row in seed_rows.plan_rows(seed_rows.read(out)):
        ran.setdefault((row["task"], row["agent"], row["preset"]), []).append(row["seed"])
    lines = ["## Run folders and how to remake them", "",
             "The run folders are not part of the published report; `pgmj study --out OUT` remakes them all"
             " (and resumes where it stopped). Each holds config.json, metrics.csv, summary.json, policy.pt and"
             " evaluation.csv. One run alone, for seed N of the row's seeds:", "",
             "| runs | seeds | command |", "|---|---|---|"]
    jobs = [(config, folder, ran.get((config.task, config.agent, config.preset))
             or range(budget.seeds_for(config.task, seeds))) for config, folder in training_jobs(Path("OUT"), budget, 1)
            if config.seed == 0]  # one row a (task, agent): the comparison's tasks make more than one seed
    jobs += [(config, folder, range(seeds))
             for config, folder in transfer_jobs(Path("OUT"), budget, 1, require_source=False)]
    jobs += [(config, folder, range(budget.race_finetune_seeds))
             for config, folder in race_finetune_jobs(Path("OUT"), budget, require_source=False) if config.seed == 0]
    for config, folder, found in jobs:
        command = train_command(config, folder).replace("seed0", "seedN").replace("--seed 0", "--seed N")
        lines.append(f"| `{folder.parent}/` | {seed_ranges(found)} | `{command}` |")
    return lines + [""]


def _provenance(meta) -> list[str]:
    """The report's first lines: the commit and command that made it, and each section's time, recorded by
    the invocation that first finished it (`pgmj.study.provenance`)."""
    timings = meta.get("timings") or {}
    lines = [f"Made by `{meta.get('command', 'pgmj study')}` from commit {meta.get('commit', 'unknown')}."]
    if timings:
        total = sum(t["seconds"] for t in timings.values())
        made = sorted({(t["commit"], t["command"]) for t in timings.values()}
                      | {(m["commit"], m["command"]) for t in timings.values() for m in t.get("more", ())})
        lines += [f"Wall time {total / 60:.1f} min in all, by section: "
                  + ", ".join(f"{name} {t['seconds'] / 60:.1f} min" for name, t in timings.items()) + "."]
        if made != [(meta.get("commit"), meta.get("command"))]:
            lines += ["The sections were computed by " + "; ".join(f"`{c}` at commit {h}" for h, c in made)
                      + " (a resumed study reuses finished runs and sections)."]
    return [" ".join(lines), ""]


SIGNED_ZERO = re.compile(r"(?<![\w.])[-+−](0(?:\.0+)?)(?![\d.]*[1-9])(?![\d.])")


def unsigned_zeros(text: str) -> str:
    """"-0.000", "+0.00" and "−0" written as the zeros they are (a rounded eigenvalue, a shift of nothing)."""
    return SIGNED_ZERO.sub(r"\1", text)


def validation_row(part) -> tuple:
    """The Summary's validation row (question, verdict, figure, heading): each check PASS or FAIL with its goals."""
    checks = [f"`{name}` {'PASS' if check_passed(check) else 'FAIL'} ({sum(v['passed'] for v in check['verdicts'])}"
              f" of {len(check['verdicts'])} goals)" for name, check in part.items()]
    return "Do the models match their references?", "; ".join(checks), None, VALIDATION


def _comparison_section(out, budget, seeds, agents, gym_task) -> list[str]:
    """Under the episodes to solve: the MuJoCo–Gym profiles and what a fixed design could detect."""
    from pgmj.study import comparison, profiles

    lines = findings.design_table(out, budget, seeds, agents, gym_task)
    arms = {agent: dict(zip(("MuJoCo", "Gym"), pair)) for agent, pair in comparison.arms(out, budget, seeds, agents).items()
            if all(len(arm) >= 2 for arm in pair)}
    if arms:
        png = out / "profiles-cartpole-mujoco-vs-gym.png"
        cap = max(budget.episodes[task] for task in ("cartpole/balance_v0", gym_task))
        profiles.plot(arms, cap, png, f"cartpole/balance_v0 against {gym_task}: fraction of seeds solved by τ")
        lines += ["### Performance profiles, MuJoCo against Gym", "", f"![performance profiles]({png.name})", ""]
    return lines


def _cross(part) -> list[str]:
    """The cross matrix's tables (`pgmj.study.cross.findings`), cell by cell, under a section of their own."""
    from pgmj.study import cross

    lines = cross.findings(part)
    return ["## The cross matrix, cell by cell", "", *lines] if lines else []


def write(out: Path, meta: dict, parts: dict) -> Path:
    from pgmj.training.files import atomic_write_text

    budget = meta["budget"]
    machine = meta["machine"]
    versions = ", ".join(f"{k} {v}" for k, v in machine["versions"].items())
    lines = [f"# pgmj study{' (quick)' if meta['quick'] else ''}", ""]
    lines += _provenance(meta)
    from pgmj.study.plan import COMPARISON_TASKS

    design = budget.comparison_design(meta["seeds"])
    tasks = ", ".join(f"`{task}`" for task in COMPARISON_TASKS)
    looks = "" if design is None else findings.listed(design.looks)
    comparison = ("" if design is None or design.looks == (meta["seeds"],) else
                  f" (on {tasks}, the MuJoCo–Gym comparison: {looks} seeds an agent, while its verdict is open)"
                  if len(design.looks) > 1 else f" ({looks} on {tasks}: the MuJoCo–Gym comparison)")
    lines += [f"{meta['date']}; {findings.counted(meta['seeds'], 'seed')} per (task, agent){comparison}; backend"
             f" {meta['backend']} with {findings.counted(meta['workers'], 'worker')}; this invocation took"
             f" {meta['wall_time'] / 60:.1f} min.", "",
             f"Machine: {machine['platform']}, {machine['processor']}, {machine['cpus']} CPUs"
             f" (torch's {machine['kernels']} kernels), Python {machine['python']}. Versions: {versions}. A seed's"
             " run repeats bit for bit with these versions on such a CPU; another release or CPU can move it"
             " (README, Versions).", "",
             "Budget: episode caps " + ", ".join(f"`{task}` {cap}" for task, cap in budget.episodes.items())
             + f"; transfer {findings.counted(budget.transfer_episodes, 'episode')};"
             f" {findings.counted(budget.evaluation_episodes, 'evaluation episode')} per policy.", ""]
    lines += _plan(budget, meta["seeds"], meta["quick"])
    from pgmj.study.plan import DISCRETE_AGENTS, GYM_CARTPOLE, PAPER_AGENTS

    agents = PAPER_AGENTS + DISCRETE_AGENTS
    found = findings.collect(out, budget, meta["seeds"], parts, "cartpole/balance_v0", GYM_CARTPOLE, agents)
    lines += summary.lines(found, [validation_row(parts["validation"])])
    lines += findings.section(found, out, budget, meta["seeds"], GYM_CARTPOLE)
    lines += _training(parts["training"])
    if GYM_CARTPOLE in budget.episodes:
        lines += findings.done_right(out, budget, meta["seeds"], "cartpole/balance_v0")
        lines += _comparison_section(out, budget, meta["seeds"], agents, GYM_CARTPOLE)
    lines += _analogy(parts["analogy"])
    lines += _transfer(parts["zero-shot"], parts["transfer"], parts.get("controls", ()))
    lines += race_transfer.finding(parts.get("race-transfer"))
    lines += race_policies.finding(parts.get("race"), findings.track_map_figure(parts.get("race"), out))
    lines += race_films.report_lines(parts.get("race-videos"))
    lines += _cross(parts.get("cross"))
    lines += _validation(parts["validation"])
    lines += _videos(parts["videos"])
    lines += _run_folders(out, budget, meta["seeds"])
    path = out / "report.md"
    atomic_write_text(path, unsigned_zeros("\n".join(lines) + "\n"))
    return path


__all__ = ["check_passed", "write"]
