"""The closed-loop check: each trained cart-pole policy, linearised at the origin, closes the car's lane loop.

For a policy (a run folder as `pgmj train` writes it, read by `load_policy`) and a transfer view
(`pgmj.study.transfer.CartPoleView`: its scale and its action mapping, reused, not copied), the policy is
a function of the lane observation y = (e_y, ė_y, e_ψ, ė_ψ) into the car's input as the task gives it
(`pgmj.study.lane_servo`). Its gain K = ∂u/∂y at y = 0, by centred differences of `GAIN_STEP`, is:

| source task                   | lane task                 | u                | what is linearised                                                   |
|-------------------------------|---------------------------|------------------|----------------------------------------------------------------------|
| ``cartpole/balance_continuous`` | ``f1tenth/lane_continuous`` | target φ (rad) | the greedy action (the Gaussian's mean through the view's F → φ), the action the evaluation takes |
| ``cartpole/balance``          | ``f1tenth/lane``          | φ̇ (rad/s)        | the expected steering rate E[u] = Σ_a π(a|y)·φ̇(a), φ̇(a) = ±3.2 rad/s by the rate rule (`lane_servo.rate_of_action`) |

Why E[u] for the discrete policy: its action is a rate, so φ_ref integrates it, and a policy sampling its
actions drives φ_ref on average by E[u] with a zero-mean random walk of ±0.064 rad steps around it. The
greedy policy is the relay u = −3.2·sign(Δlogit) on the same switching line; E[u]'s gain is that relay's
smoothed by the policy's own temperature, so it predicts the sampling policy (evaluated with
``greedy=False``) directly and the greedy one only as far as the relay's chatter behaves like that gain. Both
returns are tabulated.

The closed loop A_z + B_z·K·C_z (per control step, the single-track plant for the slip car the tasks drive)
is stable when every continuous eigenvalue log(λ_d)/τ has a negative real part. Its prediction, *stable*,
is set against the zero-shot return: the lane kept when the mean return is at least `transfer.KEEP_LANE`.
The linearisation is about straight driving; the lane's bends (a_y up to 0.69·μ·g at 4 m/s) are not in it.
"""

import dataclasses

import numpy as np
import torch

from pgmj.study import lane_servo, transfer

GAIN_STEP = 1e-3  # in each observation's unit: float32 weights resolve its differences to ~1e-4 relative
CHECK_SPEEDS = tuple(speed for speed, _ in transfer.ZERO_SHOT)  # 2, 3 and 4 m/s
LANE_TASKS = {False: "f1tenth/lane", True: "f1tenth/lane_continuous"}  # by whether the policy is continuous


def is_continuous(policy) -> bool:
    return not hasattr(policy.action_spec, "num_values")


def _view(policy, scale):
    from pgmj.tasks import load, parse_task

    return transfer.CartPoleView(load(*parse_task(LANE_TASKS[is_continuous(policy)])), scale)


def action_probabilities(policy, observation) -> np.ndarray:
    """π(a|observation) over the discrete actions, from the agent's own distribution (Categorical or Bernoulli)."""
    with torch.no_grad():
        distribution = policy.agent.distribution(torch.as_tensor(policy.vector(observation))[None])
    probs = distribution.probs.reshape(-1).double().numpy()
    return np.array((1.0 - probs[0], probs[0])) if probs.size == 1 else probs  # Bernoulli: π(a = 1)


def lane_input(policy, view, state) -> float:
    """The car's input (module doc's u) that `policy` gives through `view` at the lane state `state`."""
    observation = view.view_state(np.asarray(state, float))
    if is_continuous(policy):
        return float(np.asarray(view.lane_action(policy.act(observation, greedy=True))).reshape(-1)[0])
    rates = np.array([lane_servo.rate_of_action(view.lane_action(a)) for a in range(policy.action_spec.num_values)])
    return float(action_probabilities(policy, observation) @ rates)


def policy_gain(policy, view, step=GAIN_STEP) -> np.ndarray:
    """K = ∂u/∂(e_y, ė_y, e_ψ, ė_ψ) at the origin, by centred differences (4 values)."""
    gain = np.zeros(4)
    for i in range(4):
        offset = np.zeros(4)
        offset[i] = step
        gain[i] = (lane_input(policy, view, offset) - lane_input(policy, view, -offset)) / (2 * step)
    return gain


def max_real(speed, gain, action, plant="single-track") -> float:
    """The largest real part (1/s) of the closed loop's continuous eigenvalues."""
    return float(lane_servo.continuous_eigenvalues(lane_servo.closed_loop(speed, gain, plant, action)).real.max())


@dataclasses.dataclass
class Row:
    policy: str            # the run folder's agent/seed
    view: str
    speed: float
    gain: np.ndarray       # K on (e_y, ė_y, e_ψ, ė_ψ)
    max_real: float        # 1/s, single-track plant
    max_real_kinematic: float
    fast_sign: float       # K·C_z·B_z: below 0 the high-gain loop chatters about K·y = 0, above it runs off
    slow_max_real: float   # 1/s: the high-gain loop's slow modes (the zeros), the largest real part
    greedy_return: float
    sampled_return: float | None  # discrete policies only

    @property
    def stable(self) -> bool:
        return self.max_real < 0

    @property
    def sliding_stable(self) -> bool:
        """The high-gain prediction: chatter toward the switching line, and the motion on it stable."""
        return self.fast_sign < 0 and self.slow_max_real < 0

    @property
    def either_stable(self) -> bool:
        """Stable at the policy's own gain, or, where that gain is too high for the sampled loop, in its limit."""
        return self.stable or self.sliding_stable

    def kept(self, returns="greedy") -> bool:
        value = self.greedy_return if returns == "greedy" else self.sampled_return
        return value >= transfer.KEEP_LANE


def check_policy(folder, name=None, episodes=3, seed=0, pairs=transfer.ZERO_SHOT) -> list:
    """The closed-loop check of one run folder (`load_policy`) at each (speed, views) of `pairs`: a list of `Row`."""
    from pgmj.training.policy_io import load_policy

    return check(load_policy(folder), name or str(folder), episodes, seed, pairs)


def check(policy, name, episodes=3, seed=0, pairs=transfer.ZERO_SHOT) -> list:
    """`check_policy` for a policy object: ``act(observation, greedy)`` and ``action_spec``, and for a discrete one
    ``agent.distribution`` and ``vector`` as `pgmj.training.policy_io.Policy` has them."""
    continuous = is_continuous(policy)
    action = "target" if continuous else "rate"
    rows = []
    for speed, scales in pairs:
        for scale in scales:
            gain = policy_gain(policy, _view(policy, scale))
            task = LANE_TASKS[continuous]
            greedy = transfer.evaluate(policy, task, episodes, seed=seed, scale=scale, speed=speed)
            sampled = None
            if not continuous:
                with torch.random.fork_rng(devices=[]):
                    torch.manual_seed(seed)
                    sampled = float(np.mean(transfer.evaluate(policy, task, episodes, seed=seed, scale=scale,
                                                              greedy=False, speed=speed)))
            fast, slow = lane_servo.high_gain_limit(speed, gain, action=action)
            rows.append(Row(name, scale, speed, gain, max_real(speed, gain, action),
                            max_real(speed, gain, action, "kinematic"), fast, float(slow.real.max()),
                            float(np.mean(greedy)), sampled))
    return rows


PREDICTIONS = {"linear": "stable", "high-gain": "sliding_stable", "either": "either_stable"}  # a Row's predictions of the lane kept


def agreements(rows, returns="greedy", prediction="linear") -> tuple:
    """(the rows whose `prediction` matches the lane kept, the rows judged) for `returns` greedy or sampled."""
    judged = [row for row in rows if returns == "greedy" or row.sampled_return is not None]
    return sum(getattr(row, PREDICTIONS[prediction]) == row.kept(returns) for row in judged), len(judged)


def _yes(row, prediction, returns):
    if returns == "sampled" and row.sampled_return is None:
        return "—"
    return "yes" if getattr(row, PREDICTIONS[prediction]) == row.kept(returns) else "no"


def format_table(rows) -> str:
    lines = ["| policy | view | speed m/s | K on (e_y, ė_y, e_ψ, ė_ψ) | max Re λ 1/s | max Re λ, KS plant |"
             " K·C·B | slow max Re λ | greedy return | sampled return | agrees: linear (greedy, sampled) |"
             " agrees: high gain (greedy, sampled) |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]  # 'either' is counted in the text
    for row in rows:
        sampled = "—" if row.sampled_return is None else f"{row.sampled_return:.0f}"
        lines.append(f"| {row.policy} | {row.view} | {row.speed:g} | {', '.join(f'{k:+.3g}' for k in row.gain)} |"
                     f" {row.max_real:+.1f} | {row.max_real_kinematic:+.1f} | {row.fast_sign:+.3g} |"
                     f" {row.slow_max_real:+.2f} | {row.greedy_return:.0f} | {sampled} |"
                     f" {_yes(row, 'linear', 'greedy')}, {_yes(row, 'linear', 'sampled')} |"
                     f" {_yes(row, 'high-gain', 'greedy')}, {_yes(row, 'high-gain', 'sampled')} |")
    return "\n".join(lines)


def format_closed_loop(rows, dropped=0) -> str:
    """The finding's paragraph and its table."""
    counts = {(p, r): agreements(rows, r, p) for p in PREDICTIONS for r in ("greedy", "sampled")}
    said = lambda p: (f"{counts[(p, 'greedy')][0]} of {counts[(p, 'greedy')][1]} greedy evaluations and"
                      f" {counts[(p, 'sampled')][0]} of {counts[(p, 'sampled')][1]} sampled ones")
    stable = sum(row.stable for row in rows)
    sliding = sum(row.sliding_stable for row in rows)
    text = [
        f"Closed-loop check: {len({row.policy for row in rows})} trained cart-pole policies, each linearised at the"
        " origin (continuous: the mean action's gain K; discrete: the expected steering rate's), close the slip car's"
        " lane loop through each view, the car linearised with the action as the task gives it (steering rate or"
        " target φ, through φ_ref and the wheels' servo; `pgmj.study.lane_servo`), about straight driving."
        + (f" {dropped} policies that did not solve their own cart-pole were left out." if dropped else ""),
        f"At the policies' own gains {stable} of {len(rows)} loops are stable (every Re λ < 0); where a"
        " policy's gain is too high for the 50 Hz loop, the lock and the rate limit bound what the linear loop"
        " says diverges. Linear stability agrees with the lane kept"
        f" (mean return ≥ {transfer.KEEP_LANE:g}) in {said('linear')}.",
        f"The high-gain limit (the relay or saturating policy on its switching line K·y = 0: it chatters about the"
        " line when K·C·B < 0, and moves on it by the loop's zeros, the slow modes) predicts the lane kept in"
        f" {sliding} of {len(rows)} loops and agrees in {said('high-gain')}. Either prediction (stable at the"
        f" policy's gain, or in its high-gain limit) agrees in {said('either')}.",
        "",
        format_table(rows),
    ]
    return "\n".join(text)


# --- the study's use ------------------------------------------------------------------------------------------------

STUDY_SEEDS = 3     # the first seeds of each agent's cart-pole runs that the study checks
STUDY_EPISODES = 2  # zero-shot episodes per (policy, view, speed), greedy and sampled


def study_folders(out, seeds=STUDY_SEEDS) -> tuple:
    """([(name, run folder)] of the solved cart-pole runs under the study folder `out`, the unsolved left out)."""
    import json

    from pgmj.study.plan import CONTINUOUS_AGENTS, DISCRETE_AGENTS, TRANSFER_SOURCE, run_folder

    chosen, dropped = [], 0
    for task, agents in ((TRANSFER_SOURCE, DISCRETE_AGENTS), ("cartpole/balance_continuous", CONTINUOUS_AGENTS)):
        for agent in agents:
            for seed in range(seeds):
                folder = run_folder(out, task, agent, seed)
                if not (folder / "policy.pt").is_file():
                    continue
                summary = folder / "summary.json"
                if summary.is_file() and not json.loads(summary.read_text()).get("solved"):
                    dropped += 1
                    continue
                chosen.append((f"{task.split('/')[1]} {agent} s{seed}", folder))
    return chosen, dropped


def study_check(out, seeds=STUDY_SEEDS, episodes=STUDY_EPISODES) -> dict:
    """The analogy section's closed-loop part: the text, and the agreement counts the finding quotes."""
    folders, dropped = study_folders(out, seeds)
    rows = [row for name, folder in folders for row in check_policy(folder, name, episodes)]
    return {"text": format_closed_loop(rows, dropped) if rows else "(no trained cart-pole policies to check)",
            "agreements": {f"{p}/{r}": list(agreements(rows, r, p)) for p in PREDICTIONS for r in ("greedy", "sampled")},
            "policies": len(folders), "dropped": dropped, "loops": len(rows)}


def finding(part) -> str:
    """The analogy finding's closed-loop sentences, from `study_check`'s dict (empty without one)."""
    if not part or not part.get("loops"):
        return ""
    count = lambda key: "{} of {}".format(*part["agreements"][key])
    linear, high = part["agreements"]["linear/greedy"][0], part["agreements"]["high-gain/greedy"][0]
    verdict = ("the switching line the view draws predicts the transfer better than the loop at the policies' own"
               " gains" if high > linear else "the switching line predicts no better than the loop at the policies'"
               " own gains")
    return (f"Closed loop ({part['policies']} policies, {part['loops']} loops; the car linearised with the steering"
            " rate or target as the tasks give it): linear stability at the policies' own gains agrees with the"
            f" lane kept in {count('linear/greedy')} greedy evaluations; the high-gain limit (the switching line and"
            f" its slow modes) in {count('high-gain/greedy')} ({count('high-gain/sampled')} sampled): {verdict}.")
