"""The one lap driver: a driver's episode of the race, and what `pgmj race`, the videos' checks, the controls and
the study read from it.

`drive_race(env, act)`: ``act(observation)`` gives each action (a driver's `act` on the observation, or a trained
policy's); the row has the laps, the lap times (s; the first from rest), whether and where the car left the track
(`pgmj.tasks.race.Race.left_track`), the progress (m) and the time (s).
"""


def drive_race(env, act, reset=None) -> dict:
    """One episode of the dm_control race `env`, each action ``act(observation)``; `reset` (if any) called after the
    env's reset (a driver reading the track). Its laps, lap times, off_track, left_track, progress, time."""
    timestep = env.reset()
    if reset is not None:
        reset()
    while not timestep.last():
        timestep = env.step(act(timestep.observation))
    info = env.task.step_info()
    return {"laps": int(info["laps"]), "lap_times": [float(t) for t in info["lap_times"]],
            "off_track": bool(info["off_track"]), "left_track": env.task.left_track,
            "progress": float(info["progress"]), "time": float(info["time"]), "finished": bool(info["is_success"])}


def drive_driver(env, driver) -> dict:
    """`drive_race` with a driver object (``act(observation)``, and ``reset()`` where it has one)."""
    return drive_race(env, driver.act, getattr(driver, "reset", None))
