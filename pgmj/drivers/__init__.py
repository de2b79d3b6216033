"""The classical drivers, one home: the race's and the lane's, below the study, which composes them.

| name (``pgmj race --driver``)  | driver                                            | sees                                    |
|--------------------------------|---------------------------------------------------|-----------------------------------------|
| ``racing-line`` (``baseline``) | `racing_line.RacingLineFollower`: minimum-curvature line, friction-limited profile, Stanley | the map and the car's pose |
| ``centreline-pure-pursuit``    | `centreline.CentrelinePurePursuit` at `centreline.PURE_PURSUIT_TUNED` | the race's observation |
| ``linear-rule``                | `centreline.LinearRule`                            | the race's observation                  |

The lane's: `lane.LaneKeeper` and the sign rules (`lane.rule`, `lane.tune_k`). The one lap driver is
`laps.drive_race`; `evaluate.race_rows` drives a driver on tracks × starts beside each track's floor.
"""

BASELINE = "racing-line"  # the best classical racer: ``--driver baseline`` and the race's ``--policy scripted``
RACE_DRIVERS = ("racing-line", "centreline-pure-pursuit", "linear-rule")


def make_driver(name: str, env, settings: dict | None = None):
    """The race driver `name` (or ``baseline``) for the dm_control race `env`, with `settings` overriding its tuned
    keyword arguments."""
    settings = dict(settings or {})
    name = BASELINE if name == "baseline" else name
    if name == "racing-line":
        from pgmj.drivers.racing_line import RacingLineFollower

        return RacingLineFollower(env, **settings)
    if name == "centreline-pure-pursuit":
        from pgmj.drivers.centreline import PURE_PURSUIT_TUNED, CentrelinePurePursuit

        return CentrelinePurePursuit(**{**PURE_PURSUIT_TUNED, **settings})
    if name == "linear-rule":
        from pgmj.drivers.centreline import LinearRule

        return LinearRule(**settings)
    raise ValueError(f"unknown driver {name!r}; valid: baseline, {', '.join(RACE_DRIVERS)}, or a training run folder")
