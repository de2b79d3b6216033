"""The study's sections, run in order and cached (see `pgmj.study`)."""

import argparse
import contextlib
import importlib
import io
import json
import math
import os
import platform
import time
from pathlib import Path

import numpy as np

from pgmj.study import comparison, gifs, provenance, race_cross, race_policies, race_transfer, report
from pgmj.study import seeds as seeds_file
from pgmj.study.plan import (CONTINUOUS_AGENTS, DISCRETE_AGENTS, TRANSFER_AGENTS, TRANSFER_SOURCE, TRANSFER_SPEED,
                             TRANSFER_TARGET, TRANSFER_VIEW,
                             race_finetune_jobs, run_folder, training_jobs, transfer_jobs)
from pgmj.training import pool, progress, stats
from pgmj.training.files import atomic_write_text
from pgmj.training.progress import progress_bar
from pgmj.training.run_files import read_metrics


def mean_ci(values):
    """(mean, half-width of its Student-t 95% CI) over seeds (`pgmj.training.stats.mean_ci`); NaN half-width for one seed."""
    ci = stats.mean_ci(values)
    return ci.mean, ci.half_width


class Sections:
    """Each section's result cached as ``OUT/sections/NAME.json``: done once, reused on resume."""

    def __init__(self, out: Path):
        self.folder = out / "sections"
        self.folder.mkdir(parents=True, exist_ok=True)
        self.computed = set()  # the sections this invocation computed (not read from their cache)

    def drop_unless(self, name, valid):
        """Forgets section `name`'s cache where ``valid(cached result)`` is false (it was made for other inputs)."""
        path = self.folder / f"{name}.json"
        if path.is_file() and not valid(json.loads(path.read_text())):
            path.unlink()

    def get(self, name, compute):
        path = self.folder / f"{name}.json"
        if path.is_file():
            return json.loads(path.read_text())
        self.computed.add(name)
        result = compute()
        atomic_write_text(path, json.dumps(result, indent=2, default=str) + "\n")
        return result


def run_check(name, argv) -> dict:
    """Runs ``pgmj validate NAME ARGV`` in this process; returns its exit status and printed text."""
    module = importlib.import_module(f"pgmj.checks.{name}")
    parser = argparse.ArgumentParser(prog=f"pgmj validate {name}")
    module.add_arguments(parser)
    buffer = io.StringIO()
    start = time.perf_counter()
    try:
        with contextlib.redirect_stdout(buffer), contextlib.redirect_stderr(buffer):
            status = module.run(parser.parse_args(argv))
        error = None
    except SystemExit as exc:  # a bad argument: argparse has written why into the buffer
        status, error = exc.code if isinstance(exc.code, int) else 2, "bad arguments"
    except Exception as exc:  # noqa: BLE001  (a failed check is reported, not fatal)
        status, error = 1, f"{type(exc).__name__}: {exc}"
    return {"status": int(status or 0), "output": buffer.getvalue(), "error": error,
            "seconds": time.perf_counter() - start, "argv": argv}


def final_return(folder) -> float:
    """A run's final return: the mean over its last 10 episodes."""
    return float(np.mean(read_metrics(folder, "return")[-10:]))


def _failures(results):
    return [{"folder": r["folder"], "error": r["error"]} for r in results if not r["ok"]]


def training_table(results):
    """compare.summarise's rows for the runs that finished, with the final-return CI and failures."""
    from pgmj.training.compare import summarise

    ok = [r for r in results if r["ok"]]
    rows = summarise([r["folder"] for r in ok]) if ok else []
    finals = {}
    for r in ok:
        key = (r["summary"]["task"], r["summary"]["agent"], r["summary"]["preset"])
        finals.setdefault(key, []).append(final_return(r["folder"]))
    for row in rows:
        row["final_return"], row["final_return_ci"] = mean_ci(finals[(row["task"], row["agent"], row["preset"])])
    return rows, _failures(results)


def longest_first(jobs):
    """The jobs with the car's first: its (task, agent) groups take several times the cart-pole's, and a pool
    that starts the longest first leaves no worker idle at the end while one long group runs."""
    return sorted(jobs, key=lambda job: not job[0].task.startswith("f1tenth/"))


def training_section(out, budget, seeds, backend, workers, ray_address, tensorboard=None):
    jobs = training_jobs(out, budget, seeds)
    train = lambda jobs: pool.run_jobs(longest_first(jobs), backend, workers, ray_address, description="training",
                                       evaluate_checkpoints=True, tensorboard=tensorboard)
    results = train(jobs)

    def record(more_jobs, more_results):  # a look's runs join the table and seeds.csv
        jobs.extend(more_jobs), results.extend(more_results)
        seeds_file.write(out, seeds_file.rows_from_runs(jobs, {str(r["folder"]): r["summary"] for r in results if r["ok"]},
                                                        out))

    record([], [])
    looks = comparison.run_looks(out, budget, seeds, train, record)  # MuJoCo against Gym: the open agents' seeds
    order = {str(folder): k for k, (_, folder) in enumerate(jobs)}
    results = sorted(results, key=lambda r: order.get(str(r["folder"]), len(order)))  # the report's order: the plan's
    rows, failures = training_table(results)
    figures = {}
    from pgmj.training.compare import plot_learning_curves

    for task, criterion, agents in budget.training_plan():
        curves = {agent: [folder for _, folder in jobs if folder.parent == run_folder(out, task, agent, 0).parent
                          and (folder / "metrics.csv").is_file()] for agent in agents}
        curves = {k: v for k, v in curves.items() if v}
        if not curves:
            continue
        metric = "running_reward" if criterion == "paper" else "mean100"
        png = out / f"curves-{task.replace('/', '-').replace(':', '-')}.png"
        plot_learning_curves(curves, png, metric=metric, title=f"{task}: {metric}, mean ± t 95% CI over seeds")
        figures[task] = png.name
    return {"rows": rows, "failures": failures, "figures": figures, "looks": looks}


def validate_one(name, argv, out) -> dict:
    """``pgmj validate NAME`` with its figures under OUT/validation/NAME, and the verdicts its goal table gave
    (`goals.recording`): one entry of the validation section."""
    from pgmj.checks import goals

    out = Path(out)
    folder = out / "validation" / name
    folder.mkdir(parents=True, exist_ok=True)
    extra = ["--out", str(folder)] if name in ("car", "video") else []
    with goals.recording() as verdicts:
        result = run_check(name, argv + extra)
    result["verdicts"] = goals.to_json(verdicts)
    result["measured"] = verdicts.figures  # every figure the check judged, by name
    result["passed"] = report.check_passed(result)
    result["figures"] = sorted(str(p.relative_to(out)) for p in folder.rglob("*.png"))
    return result


def validation_section(out, budget, workers=1):
    """Every ``pgmj validate`` check of the budget (`validate_one`): in this process, or with `workers` > 1
    in that many processes, the longest (video, 115 s of the full budget's 170 s) started first."""
    names = list(budget.validation_args)
    if workers <= 1 or len(names) <= 1:
        results = {}
        for name in names:
            progress.write(f"validate {name} ...")
            results[name] = validate_one(name, budget.validation_args[name], out)
            _report_check(name, results[name])
        return results
    from concurrent.futures import ProcessPoolExecutor
    from pgmj.training.pool import pool_context

    progress.write(f"validate {', '.join(names)} ({min(workers, len(names))} processes) ...")
    with ProcessPoolExecutor(max_workers=min(workers, len(names)), mp_context=pool_context()) as executor:
        futures = {name: executor.submit(validate_one, name, budget.validation_args[name], str(out))
                   for name in sorted(names, key=lambda name: name != "video")}
        results = {name: futures[name].result() for name in names}  # the plan's order, for the report
    for name in names:
        _report_check(name, results[name])
    return results


def _report_check(name, result):
    passed = sum(v["passed"] for v in result["verdicts"])
    progress.write(f"  validate {name}: {'PASS' if result['passed'] else 'FAIL'} ({passed} of {len(result['verdicts'])}"
                   f" goals pass, exit {result['status']}) in {result['seconds']:.0f} s")


def failed_checks(validation) -> list[str]:
    """The names of the checks in a validation section that did not pass every goal."""
    return [name for name, check in validation.items() if not report.check_passed(check)]


def best_run(out, task, agents, seeds):
    """The finished run of `task` with the highest mean return over its last 10 episodes."""
    best, best_score = None, -math.inf
    for agent in agents:
        for seed in range(seeds):
            folder = run_folder(out, task, agent, seed)
            if (folder / "policy.pt").is_file() and (folder / "metrics.csv").is_file():
                score = final_return(folder)
                if score > best_score:
                    best, best_score = folder, score
    return best, best_score


def videos_section(out, budget, seeds, videos: Path, quick):
    from pgmj.tasks import cartpole, f1tenth
    from pgmj.video import export_video

    videos.mkdir(parents=True, exist_ok=True)
    width, height = (320, 240) if quick else (640, 480)
    made = []
    for task, control_timestep in (("cartpole/balance", cartpole.CONTROL_TIMESTEP),
                                   ("f1tenth/lane", f1tenth.LANE_CONTROL_TIMESTEP)):
        folder, score = best_run(out, task, DISCRETE_AGENTS, seeds)
        if folder is None:
            made.append({"task": task, "error": "no finished run to film"})
            continue
        path = videos / f"{out.name}-{task.replace('/', '-')}-best.mp4"
        try:
            result = export_video(None, path, policy=str(folder), width=width, height=height,
                                  max_steps=round(budget.video_seconds / control_timestep), progress=True)
            gif = gifs.short_gif(path, path.with_suffix(".gif"))
            made.append({"task": task, "run": str(folder.relative_to(out)) if folder.is_relative_to(out) else str(folder),
                         "score": score, "link": os.path.relpath(path, out), "gif": os.path.relpath(gif, out),
                         **result})
        except Exception as error:  # noqa: BLE001  (reported)
            made.append({"task": task, "run": str(folder), "error": f"{type(error).__name__}: {error}"})
    return made


def analogy_section(out):
    from pgmj.study import analogy

    measured = analogy.measure()
    analogy.plot_impulse(measured, out / "analogy-impulse.png")
    unstable = max(z.real for z in measured.pole_eig_mujoco)
    fast = lambda values: analogy.format_eigenvalues([z for z in values if abs(z.real) >= analogy.MARGINAL])
    typical = measured.heading_course[0]
    return {"text": analogy.format_analogy(measured), "figure": "analogy-impulse.png",
            "pole_eigenvalues": [str(complex(z)) for z in measured.pole_eig_mujoco],
            "car_lane_eigenvalues": [str(complex(z)) for z in measured.car_eig_lane_mujoco],
            # the figures the findings quote
            "pole_unstable": float(unstable), "pole_doubling_ms": 1000 * math.log(2) / unstable,
            "lane_eigenvalues": analogy.format_eigenvalues(measured.car_eig_lane_mujoco),
            "lane_max_real": float(max(z.real for z in measured.car_eig_lane_mujoco)),
            "slip_max_real": float(max(z.real for z in measured.slip.eig_mujoco_slip if abs(z.real) >= analogy.MARGINAL)),
            "slip_modes": fast(measured.slip.eig_mujoco_slip), "rigid_modes": fast(measured.slip.eig_mujoco_rigid),
            "single_track_modes": fast(measured.slip.eig_single_track),
            "beta_slip_deg": math.degrees(typical.beta_mujoco_slip),
            "beta_rigid_deg": math.degrees(typical.beta_mujoco_rigid), "typical_ay": typical.lateral_accel,
            # issue 22 item 5: the trained policies close the car's loop (pgmj.study.closed_loop)
            "closed_loop": closed_loop_check(out)}


def closed_loop_check(out):
    from pgmj.study import closed_loop

    return closed_loop.study_check(out)


def zero_shot_returns(folder, target, episodes, seed) -> dict:
    """One run's policy, greedy, on `target` through `CartPoleView` at each of `transfer.ZERO_SHOT`'s (speed, view)
    pairs: {"VIEW@SPEED": mean return}, and its own final return."""
    import torch

    from pgmj.study.transfer import ZERO_SHOT, evaluate
    from pgmj.training.policy_io import load_policy

    torch.set_num_threads(1)  # one process a core (`zero_shot_section`)
    policy = load_policy(folder)
    returns = {f"{scale}@{speed:g}": float(np.mean(evaluate(policy, target, episodes, seed=1000 + seed, scale=scale,
                                                              speed=speed)))
               for speed, scales in ZERO_SHOT for scale in scales}
    solved = bool(json.loads((Path(folder) / "summary.json").read_text()).get("solved"))
    return {"returns": returns, "own": final_return(folder), "solved": solved}


def zero_shot_section(out, budget, seeds, workers=1):
    """Every cart-pole run's policy, greedy, on the car seen through `CartPoleView`, at both scales; the
    policies evaluated in `workers` processes (the same figures as one: each evaluation has its own seeds)."""
    from pgmj.study.transfer import ZERO_SHOT

    planned = {(task, agent) for task, _, agents in budget.training_plan() for agent in agents}
    pairs = [(TRANSFER_SOURCE, TRANSFER_TARGET, agent) for agent in DISCRETE_AGENTS]
    pairs += [("cartpole/balance_continuous", "f1tenth/lane_continuous", agent) for agent in CONTINUOUS_AGENTS]
    pairs = [pair for pair in pairs if (pair[0], pair[2]) in planned]  # a budget's plan may leave some out
    jobs = [(pair, seed, run_folder(out, pair[0], pair[2], seed)) for pair in pairs for seed in range(seeds)]
    jobs = [job for job in jobs if (job[2] / "policy.pt").is_file()]
    returns = pool.in_processes([(zero_shot_returns, (str(folder), pair[1], budget.evaluation_episodes, seed))
                                 for pair, seed, folder in jobs], workers, "zero-shot", "policy")
    results = {(pair, seed): result for (pair, seed, _), result in zip(jobs, returns)}
    rows = []
    for pair in pairs:
        source, target, agent = pair
        done = [results[(pair, seed)] for seed in range(seeds) if (pair, seed) in results]
        own = [r["own"] for r in done]
        for speed, scale in ((speed, scale) for speed, scales in ZERO_SHOT for scale in scales):
            every = [r["returns"][f"{scale}@{speed:g}"] for r in done]
            mean, ci = mean_ci(every)
            # the counts take only the policies that solved their own cart-pole: a transfer needs a source
            per_seed = [r["returns"][f"{scale}@{speed:g}"] for r in done if r.get("solved", True)]
            rows.append({"source": source, "target": target, "agent": agent, "scale": scale, "speed": speed,
                         "seeds": len(done), "return": mean, "ci": ci, "source_return": mean_ci(own)[0],
                         "per_seed": per_seed, "dropped": len(every) - len(per_seed), "own_per_seed": own})
    return rows


def controls_section(budget):
    """The reference policies on the lane at each zero-shot speed (`pgmj.study.controls`)."""
    from pgmj.study import controls

    return controls.measure(budget.evaluation_episodes, max(1, budget.evaluation_episodes // 4))


def transfer_section(out, budget, seeds, backend, workers, ray_address, tensorboard=None):
    from pgmj.training.compare import plot_learning_curves, read_run

    results = pool.run_jobs(transfer_jobs(out, budget, seeds), backend, workers, ray_address,
                            description="transfer", evaluate_checkpoints=True, tensorboard=tensorboard)
    rows = []
    curves = {}
    finished = {r["folder"] for r in results if r["ok"]}
    for agent in TRANSFER_AGENTS:
        for kind in ("finetune", "scratch"):
            folders = [run_folder(out, TRANSFER_TARGET, agent, s, kind) for s in range(seeds)]
            done = [f for f in folders if str(f) in finished]
            if not done:
                continue
            curves[f"{agent} {kind}"] = done
            first = [np.mean(read_metrics(f, "return")[:10]) for f in done]
            last = [final_return(f) for f in done]
            summaries = [read_run(f)["summary"] for f in done]
            median = stats.censored_median_ci([s["episodes_to_solve"] if s["solved"] else None for s in summaries],
                                              budget.transfer_episodes)
            greedy = stats.mean_ci(s["evaluation"]["mean"] for s in summaries if s.get("evaluation"))
            rows.append({"agent": agent, "start": kind, "seeds": len(done),
                         "first10": mean_ci(first), "last10": mean_ci(last),
                         "median_episodes_to_solve": str(median), "solved": median.solved,
                         "greedy": (greedy.mean, greedy.half_width), "cap": budget.transfer_episodes,
                         "episodes_per_seed": [s["episodes_to_solve"] if s["solved"] else None for s in summaries],
                         "greedy_per_seed": [s["evaluation"]["mean"] for s in summaries if s.get("evaluation")]})
    figure = None
    if curves:
        plot_learning_curves(curves, out / "transfer-curves.png", metric="mean100",
                             title=f"{TRANSFER_TARGET} at {TRANSFER_SPEED:g} m/s seen as a cart-pole ({TRANSFER_VIEW}"
                                   " view): fine-tuned vs scratch")
        figure = "transfer-curves.png"
    return {"rows": rows, "figure": figure, "failures": _failures(results), "speed": TRANSFER_SPEED,
            "view": TRANSFER_VIEW}


def processor() -> str:
    """The CPU's model name (Linux: /proc/cpuinfo; platform.processor() is empty there), else what platform says."""
    try:
        with open("/proc/cpuinfo") as cpuinfo:
            for line in cpuinfo:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def machine():
    import torch

    from pgmj.training.files import versions

    # The kernels torch chose for this CPU: runs of one seed agree bit for bit only where they are the same.
    return {"platform": platform.platform(), "python": platform.python_version(), "processor": processor(),
            "kernels": torch.backends.cpu.get_cpu_capability(), "cpus": os.cpu_count(), "versions": versions()}


def race_film_policies(out: Path, race) -> dict:
    """The race's films' drivers: the best PPO seed of the race section (`race_policies.judge`'s ``best``: the
    most held-out starts within 1.05x the floor, then the lowest IQM), where one was evaluated, and the baseline."""
    goal = (race or {}).get("goal")
    best = next((p for p in race["policies"] if p["name"] == goal["best"]), None) if goal else None
    return {**({f"best PPO ({best['name']})": str(out / best.get("policy", best["run"]))} if best else {}),
            "baseline": "scripted"}


def race_videos_section(out: Path, race, videos: Path, quick: bool) -> dict:
    """One lap from rest of the best race policy and of the baseline on the first test track, filmed, and their
    laps drawn over the track map (`pgmj.study.race_films`)."""
    from pgmj.study import race_films
    from pgmj.tasks.race import TEST_TRACKS

    policies = race_film_policies(out, race)
    part = race_films.race_films(out, videos, TEST_TRACKS[0], policies, quick=quick)
    for film in part["films"]:  # the report names a run by its folder in the study, as its tables do
        if Path(film["policy"]).is_relative_to(out):
            film["policy"] = Path(film["policy"]).relative_to(out).as_posix()
    return {**part, "policies": policies}


# the sections that train runs: a resume may train more of them, or compute the section again on runs it reuses
TRAINING_SECTIONS = ("training", "transfer", "race-finetune", "cross")


def finished_runs(out: Path) -> set:
    """The run folders under OUT/runs that hold a summary.json (a finished run)."""
    return {path.parent for path in (Path(out) / "runs").glob("**/summary.json")}


def run_study(out: Path, budget, seeds, backend, workers, ray_address, videos: Path, quick: bool,
              tensorboard=None, maps=()) -> Path:
    out.mkdir(parents=True, exist_ok=True)
    if backend == "ray":
        pool.connect_ray(workers, ray_address)  # fail fast, before any section runs
    sections = Sections(out)
    start = time.perf_counter()
    steps = ["training", "analogy", "validation", "videos", "zero-shot", "controls", "race-transfer",
             "race-selection", "race", "race-videos", "race-cross", "race-finetune", "transfer"]
    steps += ["cross"] * (budget.cross is not None) + ["report"]
    parts = {}

    timings = provenance.Timings(out)

    def section(name, compute):
        progress.write(f"[study {steps.index(name) + 1}/{len(steps)}] {name} ({(time.perf_counter() - start) / 60:.1f} min"
                   " so far)")
        began = time.perf_counter()
        finished = finished_runs(out) if name in TRAINING_SECTIONS else None
        parts[name] = compute()
        seconds = time.perf_counter() - began
        if finished is not None and (finished_runs(out) - finished or name in sections.computed):
            # a section that trains runs, which trained some or was computed again: this invocation's share of its
            # work is added (its runs' training, done before, stays counted)
            timings.add(name, seconds)
        else:  # a section computed again (its cache removed) is timed again: its figures are this invocation's
            timings.record(name, seconds, replace=name in sections.computed)

    section("training", lambda: training_section(out, budget, seeds, backend, workers, ray_address, tensorboard))
    section("analogy", lambda: sections.get("analogy", lambda: analogy_section(out)))
    section("validation", lambda: sections.get("validation", lambda: validation_section(out, budget, workers)))
    section("videos", lambda: sections.get("videos", lambda: videos_section(out, budget, seeds, videos, quick)))
    section("zero-shot", lambda: sections.get("zero-shot", lambda: zero_shot_section(out, budget, seeds, workers)))
    section("controls", lambda: sections.get("controls", lambda: controls_section(budget)))
    section("race-transfer", lambda: sections.get("race-transfer", lambda: race_transfer.section(out, budget, seeds,
                                                                                                 workers)))
    # the race policies (their runs trained in the training section) on the held-out tracks and `--tracks DIR`'s
    # maps: a section cached for other maps, or by the section's earlier form, is re-made
    maps = list(maps)
    # the race runs' chosen policies (`race_cross.select`): a cache made for other finished runs is re-made
    sections.drop_unless("race-selection", lambda cached: [(r["world"], r["seed"]) for r in cached.get("runs", ())]
                         == [(r["world"], r["seed"]) for r in race_cross.finished_runs(out, budget)])
    section("race-selection", lambda: sections.get("race-selection", lambda: race_cross.select(out, budget, workers)))
    sections.drop_unless("race", lambda cached: "policies" in cached and cached.get("map_files", []) == maps
                         and cached.get("selection") == parts["race-selection"])
    section("race", lambda: sections.get("race", lambda: {
        **race_policies.section(out, budget, maps, workers, parts["race-selection"]),
        "selection": parts["race-selection"]}))
    sections.drop_unless("race-videos", lambda cached: cached.get("policies") == race_film_policies(out, parts["race"]))
    section("race-videos", lambda: sections.get("race-videos", lambda: race_videos_section(out, parts["race"], videos,
                                                                                           quick)))
    sections.drop_unless("race-cross", lambda cached: cached.get("selection") == parts["race-selection"])
    section("race-cross", lambda: sections.get("race-cross", lambda: race_cross.section(out, budget,
                                                                                        parts["race-selection"], workers)))
    section("race-finetune", lambda: sections.get("race-finetune", lambda: race_cross.finetune_section(
        out, budget, backend, workers, ray_address)))
    section("transfer", lambda: transfer_section(out, budget, seeds, backend, workers, ray_address, tensorboard))
    # seeds.csv: every training run of the study, the transfers' and the cross matrix's beside the plan's
    later = transfer_jobs(out, budget, seeds) + race_finetune_jobs(out, budget)
    if budget.cross is not None:  # the cross matrix (pgmj.study.cross): its own runs, seeds and caps
        from pgmj.study import cross

        section("cross", lambda: sections.get("cross", lambda: cross.section(out, budget, backend, workers, ray_address)))
        later += cross.jobs(out, budget)
    seeds_file.add_runs(out, later)
    wall = time.perf_counter() - start
    meta = {"quick": quick, "seeds": seeds, "backend": backend, "workers": workers, "budget": budget,
            "wall_time": wall, "machine": machine(), "date": time.strftime("%Y-%m-%d %H:%M:%S %Z"),
            "commit": provenance.commit(), "command": provenance.command(), "timings": timings.records}
    progress.write(f"[study {len(steps)}/{len(steps)}] report ({wall / 60:.1f} min)")
    path = report.write(out, meta, parts)
    from pgmj.study import html

    html.write(path)  # report.html beside it: the same content, the videos inline
    return path
