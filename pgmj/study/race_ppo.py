"""The race PPO against the tuned pure pursuit on the held-out tracks (issue 22, item 1).

CleanRL's continuous PPO (``scripts/cleanrl_ppo.py``, which trains it) acts through `ContinuousAgent`; its
policy, trained on the `TRAIN_TRACKS` by the commands of ``docs/race_ppo/README.md`` (~35 CPU-minutes, more
than the study's budget), is committed as `POLICY`, and the study only evaluates it. `evaluate_race` drives
its mean action greedily and the tuned pure pursuit (`pgmj.scripted.PURE_PURSUIT_TUNED`) from the same starts
(reset seeds 0, 1, ...) on every test track, two laps each (`pgmj.tasks.race.RACE_LAPS`: lap 1 from rest,
lap 2 flying), and measures each episode's lateral acceleration a_y as `pgmj validate car` does
(`pgmj.checks.car_measure.lateral_acceleration` of the centre of mass, over its 0.2 s window). Declared before the
evaluation:

| goal                                                    | judged by                                         |
|---------------------------------------------------------|---------------------------------------------------|
| PPO's median lap time within 5% of the pure pursuit's, or better (`LAP_TIME_GOAL`) | the medians over (track, start) of lap 1 and of lap 2, an unfinished lap the slowest |
| the pure pursuit's peak a_y between 0.7·μ·g (`PEAK_AY_GOAL`) and the friction ceiling (`pgmj.reference.limit.FRICTION_CEILING`, 1.02·μ·g) | per test track, the highest over its starts that stayed on the track (a start that left it is judged on nothing: its slide is no cornering) |

The agent's spaces on ``pgmj/F1TenthRace-v0``:

| space       | shape | meaning                                                                              |
|-------------|-------|--------------------------------------------------------------------------------------|
| observation | (16,) | the race's state, raw: normalised inside by the saved running mean and variance, clipped to ±10 |
| action      | (2,)  | (a, φ) in [−1, 1] each, mapped affinely onto the env's bounds (`env_actions`)         |
"""

import math
from pathlib import Path

import numpy as np
import torch
from torch import nn
from torch.distributions.normal import Normal

from pgmj.reference.limit import FRICTION_CEILING
from pgmj.tasks.race import RACE_LAPS

RACE_ID = "pgmj/F1TenthRace-v0"
POLICY = Path(__file__).resolve().parents[2] / "docs" / "race_ppo" / "ppo_race.pt"
TRAINING = ("`scripts/cleanrl_ppo.py` on the train tracks, 1,198,080 steps from scratch, then 798,720 steps more"
            " at a lower learning rate (the two commands of `docs/race_ppo/README.md`)")
LAP_TIME_GOAL = 1.05  # PPO's median lap time at most 5% above the pure pursuit's (issue 22)
PEAK_AY_GOAL = 0.7  # the pure pursuit's peak a_y, in μg (issue 22)
OBSERVATION_CLIP = 10.0  # ppo_continuous_action.py's clip of the normalised observation
POLICIES = {"ppo": "PPO", "pure_pursuit": "pure pursuit"}


def layer_init(layer, std=np.sqrt(2), bias_const=0.0):
    """CleanRL's orthogonal initialisation."""
    torch.nn.init.orthogonal_(layer.weight, std)
    torch.nn.init.constant_(layer.bias, bias_const)
    return layer


def mlp(size, out, std):
    """CleanRL's 64-64 tanh network, its last layer initialised with `std`."""
    return nn.Sequential(layer_init(nn.Linear(size, 64)), nn.Tanh(), layer_init(nn.Linear(64, 64)), nn.Tanh(),
                         layer_init(nn.Linear(64, out), std=std))


class ContinuousAgent(nn.Module):
    """ppo_continuous_action.py's: a Gaussian in [−1, 1] per action axis and a value, on the normalised observation.
    The normaliser's statistics ride along as buffers, so a saved state_dict acts on raw observations (`greedy`)."""

    def __init__(self, observation_size: int, action_size: int):
        super().__init__()
        self.critic = mlp(observation_size, 1, std=1.0)
        self.actor_mean = mlp(observation_size, action_size, std=0.01)
        self.actor_logstd = nn.Parameter(torch.zeros(1, action_size))
        self.register_buffer("obs_mean", torch.zeros(observation_size, dtype=torch.float64))
        self.register_buffer("obs_var", torch.ones(observation_size, dtype=torch.float64))
        self.register_buffer("obs_count", torch.tensor(0.0, dtype=torch.float64))  # observations behind them

    def get_value(self, x):
        return self.critic(x)

    def get_action_and_value(self, x, action=None):
        mean = self.actor_mean(x)
        probs = Normal(mean, self.actor_logstd.expand_as(mean).exp())
        if action is None:
            action = probs.sample()
        return action, probs.log_prob(action).sum(1), probs.entropy().sum(1), self.critic(x)

    def greedy(self, observation) -> np.ndarray:
        """The mean action, in [−1, 1], for raw observations (N, size)."""
        x = (torch.as_tensor(observation, dtype=torch.float64) - self.obs_mean) / torch.sqrt(self.obs_var + 1e-8)
        with torch.no_grad():
            return self.actor_mean(x.clamp(-OBSERVATION_CLIP, OBSERVATION_CLIP).float()).clamp(-1.0, 1.0).numpy()


def load_agent(path=POLICY) -> ContinuousAgent:
    """A `ContinuousAgent` from its saved state_dict (``torch.load(weights_only=True)``), sized by the file; a
    missing, corrupt or foreign file is one sentence (ValueError)."""
    from pgmj.training.files import load_torch_file

    try:
        state = load_torch_file(path)
    except (FileNotFoundError, ValueError) as error:  # load_torch_file's sentence, naming the argument
        raise ValueError(f"path: {error}") from None
    shapes = {key: tuple(value.shape) for key, value in state.items()} if isinstance(state, dict) else {}
    if len(shapes.get("obs_mean", ())) != 1 or len(shapes.get("actor_logstd", ())) != 2:
        raise ValueError(f"path: {path} is not a state_dict of the race PPO's ContinuousAgent")
    agent = ContinuousAgent(shapes["obs_mean"][0], shapes["actor_logstd"][1])
    try:
        agent.load_state_dict(state)
    except RuntimeError:
        raise ValueError(f"path: {path} does not fit the race PPO's ContinuousAgent (its keys or shapes differ)") from None
    return agent


def env_actions(action, space):
    """The policy's actions as the env's: a Box's from [−1, 1] onto its bounds (then clipped), a Discrete's as is."""
    import gymnasium

    if isinstance(space, gymnasium.spaces.Discrete):
        return action
    low, high = space.low, space.high
    return np.clip(low + 0.5 * (np.asarray(action, dtype=np.float64) + 1.0) * (high - low), low, high)


def drive_laps(env_id, track, seed, act) -> dict:
    """One episode on `track` from reset seed `seed`, `act` mapping each observation to the env's action: its laps,
    lap times (s; the first from rest), whether it left the track, its progress (m), time (s), and the peak and the
    95th percentile of its |a_y| (m/s²)."""
    import gymnasium

    from pgmj.checks.car_measure import centre_of_mass_xy, lateral_acceleration

    env = gymnasium.make(env_id, track=track)
    observation, info = env.reset(seed=seed)
    physics = env.unwrapped.physics
    positions = [centre_of_mass_xy(physics)]
    done = False
    while not done:
        observation, _, terminated, truncated, info = env.step(act(observation, env.action_space))
        positions.append(centre_of_mass_xy(physics))
        done = terminated or truncated
    lateral = np.abs(lateral_acceleration(np.array(positions), env.unwrapped.dt))
    env.close()
    return {"track": track, "seed": seed, "laps": int(info["laps"]), "lap_times": [float(t) for t in info["lap_times"]],
            "off_track": bool(info["off_track"]), "progress": float(info["progress"]), "time": float(info["time"]),
            "peak_ay": float(lateral.max()), "ay_95": float(np.percentile(lateral, 95))}


def median_lap(rows, lap) -> float:
    """The median over `rows` of lap `lap`'s time (s), a lap not finished counting as infinitely slow."""
    return float(np.median([row["lap_times"][lap] if len(row["lap_times"]) > lap else math.inf for row in rows]))


def evaluate_race(agent, env_id=RACE_ID, seeds=1) -> dict:
    """The agent's mean action and the tuned pure pursuit, each driven on every test track from each seed; the
    medians of each lap (None: unfinished, as JSON has no infinity)."""
    from pgmj.reference.bicycle import G
    from pgmj.drivers.centreline import PURE_PURSUIT_TUNED
    from pgmj.drivers.centreline import CentrelinePurePursuit as PurePursuit
    from pgmj.tasks.race import CAR, TEST_TRACKS

    pursuit = PurePursuit(**PURE_PURSUIT_TUNED)
    policies = {"ppo": lambda obs, space: env_actions(agent.greedy(obs[None])[0], space),
                "pure_pursuit": lambda obs, space: pursuit.act({"state": obs})}
    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # 64-wide layers: torch's intra-op threads only cost here
    try:
        rows = {name: [drive_laps(env_id, track, seed, act) for track in TEST_TRACKS for seed in range(seeds)]
                for name, act in policies.items()}
    finally:
        torch.set_num_threads(threads)
    finite = lambda x: x if math.isfinite(x) else None  # noqa: E731
    return {"tracks": list(TEST_TRACKS), "seeds": seeds, "pure_pursuit": PURE_PURSUIT_TUNED, "mu_g": CAR.mu * G,
            "rows": rows, "median_lap_times": {name: [finite(median_lap(rows[name], lap)) for lap in (0, 1)]
                                               for name in rows}}


def lap_goal(ppo, pursuit) -> tuple:
    """(ratio PPO / pure pursuit or None, goal met, the words): medians in s, None for unfinished."""
    if ppo is None and pursuit is None:
        return None, False, "both unfinished: undecided"
    if pursuit is None:
        return None, True, "met (the pure pursuit's unfinished)"
    if ppo is None:
        return None, False, "not met (PPO's unfinished)"
    ratio = ppo / pursuit
    return ratio, ratio <= LAP_TIME_GOAL, f"{'met' if ratio <= LAP_TIME_GOAL else 'not met'} (ratio {ratio:.3f})"


def _seconds(value) -> str:
    return "—" if value is None or not math.isfinite(value) else f"{value:.2f}"


def peak_ay(rows, track, mu_g, key="peak_ay") -> float | None:
    """A track's peak a_y over its starts that stayed on the track (or, with ``key="ay_95"``, the largest 95th
    percentile), in μg; None where every start left it."""
    kept = [row[key] for row in rows if row["track"] == track and not row["off_track"]]
    return max(kept) / mu_g if kept else None


def peak_ay_met(peak) -> bool:
    """The pure pursuit's goal: PEAK_AY_GOAL ≤ peak ≤ the friction ceiling (a peak above it is a measure or a
    contact gone wrong, not cornering)."""
    return peak is not None and PEAK_AY_GOAL <= peak <= FRICTION_CEILING


def _mu_g(value) -> str:
    return "—" if value is None else f"{value:.2f}"


def table(result) -> list[str]:
    """The per-track table (laps finished over the starts; lap times the medians over them, — unfinished) and the
    medians against the goal, as Markdown lines."""
    rows, mu_g = result["rows"], result["mu_g"]
    lines = ["| track | laps PPO | laps pure pursuit | lap 1 PPO (s) | lap 1 pure pursuit (s) | lap 2 PPO (s) |"
             " lap 2 pure pursuit (s) | peak a_y PPO / μg | peak a_y pure pursuit / μg | 95th pct a_y pure pursuit / μg |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for track in result["tracks"]:
        mine = {name: [row for row in rows[name] if row["track"] == track] for name in POLICIES}
        laps = [f"{sum(r['laps'] for r in mine[name])}/{RACE_LAPS * len(mine[name])}" for name in POLICIES]
        times = [_seconds(median_lap(mine[name], lap)) for lap in (0, 1) for name in POLICIES]
        peaks = [_mu_g(peak_ay(rows[name], track, mu_g)) for name in POLICIES]
        peaks.append(_mu_g(peak_ay(rows['pure_pursuit'], track, mu_g, 'ay_95')))
        lines.append(f"| {track} | " + " | ".join(laps + times + peaks) + " |")
    lines += ["", "| median over tracks × starts | PPO (s) | pure pursuit (s) | within 5% or better |", "|---|---|---|---|"]
    for lap, label in ((0, "lap 1, from rest"), (1, "lap 2, flying")):
        ppo, pursuit = (result["median_lap_times"][name][lap] for name in POLICIES)
        lines.append(f"| median {label} | {_seconds(ppo)} | {_seconds(pursuit)} | {lap_goal(ppo, pursuit)[2]} |")
    return lines


def section(budget) -> dict:
    """The study's race PPO: `POLICY` and the pure pursuit from `budget.race_starts` starts on each test track
    (or why it is not evaluated)."""
    if not POLICY.is_file():
        return {"missing": str(POLICY)}
    return {"policy": POLICY.relative_to(POLICY.parents[2]).as_posix(), "policy_bytes": POLICY.stat().st_size,
            **evaluate_race(load_agent(POLICY), RACE_ID, budget.race_starts)}


TITLE = "The race PPO against the pure pursuit"


def finding(section) -> list[str]:
    """The report's paragraph and table for `section` (`section`'s dict)."""
    if not section:
        return []
    if "missing" in section:
        return [f"### {TITLE}", "", f"Not evaluated: the race PPO's policy `{section['missing']}` is not there.", ""]
    pursuit = ", ".join(f"{k} = {v:g}" for k, v in section["pure_pursuit"].items())
    return [f"### {TITLE}", "",
            f"CleanRL's continuous PPO on `{RACE_ID}` (`pgmj.study.race_ppo`): the committed policy"
            f" `{section['policy']}` ({section['policy_bytes']:,} bytes), trained by {TRAINING}, not trained by the"
            f" study. Its mean action and the tuned pure pursuit ({pursuit} m) drive {RACE_LAPS} laps (lap 1 from rest,"
            f" lap 2 flying) from the same {section['seeds']} starts (reset seeds 0–{section['seeds'] - 1}) on each"
            f" held-out track. Laps: finished over the starts; lap times: medians over the starts, — where fewer"
            f" than half finished it. Peak a_y: the largest lateral acceleration of the centre of mass over the"
            f" starts that stayed on the track, — where none did (`pgmj validate car`'s measure,"
            f" `pgmj.checks.car_measure.lateral_acceleration`, 0.2 s window), in μg = {section['mu_g']:.2f} m/s²;"
            f" the 95th percentile shows the level held in the bends. The goals: PPO's median lap within"
            f" {100 * (LAP_TIME_GOAL - 1):.0f}% of the pure pursuit's or better, an unfinished lap the slowest;"
            f" the pure pursuit's peak a_y between {PEAK_AY_GOAL}·μg and the friction ceiling"
            f" {FRICTION_CEILING}·μg.", "", *table(section), ""]


def verdict(section) -> list[str]:
    """The finding in one paragraph: the medians against the goal, the laps finished, the pure pursuit's a_y."""
    if not section or "missing" in section:
        return []
    medians, rows = section["median_lap_times"], section["rows"]
    goals = []
    for lap, label in ((0, "lap 1 (from rest)"), (1, "lap 2 (flying)")):
        ppo, pursuit = (medians[name][lap] for name in POLICIES)
        ppo_s, pursuit_s = (f"{m:.2f} s" if m is not None else "unfinished" for m in (ppo, pursuit))
        goals.append(f"{label} {ppo_s} against {pursuit_s}, {lap_goal(ppo, pursuit)[2]}")
    laps = "; ".join(f"{POLICIES[name]} {sum(r['laps'] for r in rows[name])}/{RACE_LAPS * len(rows[name])}"
                     for name in POLICIES)
    peaks = [peak_ay(rows["pure_pursuit"], track, section["mu_g"]) for track in section["tracks"]]
    judged = [p for p in peaks if p is not None]
    span = f"{min(judged):.2f}–{max(judged):.2f}·μg" if judged else "not measured"
    return [f"On the race's held-out tracks ({', '.join(section['tracks'])}; {section['seeds']} starts each), the"
            f" committed race PPO's median laps against the tuned pure pursuit's (the goal: within 5% or better): "
            + "; ".join(goals) + f". Laps finished: {laps}. The pure pursuit's peak a_y {span} on the tracks"
            f" it stayed on (between {PEAK_AY_GOAL} and {FRICTION_CEILING}·μg on {sum(map(peak_ay_met, peaks))} of"
            f" {len(peaks)} tracks).", ""]
