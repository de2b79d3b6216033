"""A race driver on tracks × starts, each lap beside its track's floor: the rows `pgmj race` prints and the study
reads.

A row: ``track``, ``start`` (the index of `pgmj.tasks.race.EVALUATION_STARTS`), ``laps``, ``lap_times`` (s), ``off_track``, ``left_track`` (where and
why: the corner, the edge, the arc m and the time s), ``floor`` {``from_rest``, ``flying``} (s,
`pgmj.reference.lap_time`), ``ratios`` (each lap over its floor: the first from rest, the others flying).
"""

from pgmj.drivers.laps import drive_race
from pgmj.drivers.racing_line import track_floor


def floor_ratios(lap_times, floor) -> list[float]:
    """Each lap's time over its floor: lap 1 from rest, the others flying."""
    return [t / (floor.from_rest if k == 0 else floor.flying) for k, t in enumerate(lap_times)]


def race_row(env, act, reset=None, track_name=None, start=None) -> dict:
    """One episode of `env` driven by ``act(observation)`` (`drive_race`), with the track's floor and the ratios."""
    row = drive_race(env, act, reset)
    floor = track_floor(env.task.track)
    return {"track": track_name, "start": start, **row, "floor": floor.as_dict(),
            "ratios": floor_ratios(row["lap_times"], floor)}


def race_env(track, start, laps=None, world=None):
    """The dm_control race on `track` from start `start`: the `pgmj.tasks.race.EVALUATION_STARTS` (e_y, e_ψ) of that
    index (past the last, reset seed `start`'s draw within ±0.3 m, ±0.1 rad), or an (e_y m, e_ψ rad) pair given;
    `laps` laps (None: the race's
    default), `world` {"domain": "f1tenth"|"bicycle", and its ``tyre`` or ``model``}."""
    from pgmj.tasks import load
    from pgmj.tasks.race import EVALUATION_STARTS, RACE_LAPS

    world = dict(world or {"domain": "f1tenth"})
    domain = world.pop("domain")
    if isinstance(start, tuple):
        pose, seed = {"start": start}, 0
    else:
        pose = ({"start": EVALUATION_STARTS[start]} if start < len(EVALUATION_STARTS)
                else {"start_range": 0.3, "start_heading": 0.1})
        seed = start
    kwargs = {"track": track, "random": seed, "laps": RACE_LAPS if laps is None else laps, **pose, **world}
    return load(domain, "race", task_kwargs=kwargs)


def race_rows(driver, tracks, starts, settings=None, laps=None, world=None) -> list[dict]:
    """`race_row` of the named classical `driver` (`pgmj.drivers.make_driver`) on every track × start."""
    from pgmj.drivers import make_driver

    rows = []
    for track in tracks:
        for start in starts:
            env = race_env(track, start, laps, world)
            chosen = make_driver(driver, env, settings)
            rows.append(race_row(env, chosen.act, getattr(chosen, "reset", None), _name(track), start))
    return rows


def _name(track) -> str:
    return track if isinstance(track, str) else str(track) if isinstance(track, int) else "track"
