"""What the report shows of the race: one lap of a driver or trained policy on a track, filmed with its edges and
racing line (`film_lap`), and given laps drawn over the track's map (`lap_map`); `race_films` does both for the
best policy and the baseline, and `report_lines` writes them up (each lap beside the track's floor).

    film = film_lap(out / "videos" / "ginkgo-ppo.mp4", "runs/race-ppo-3", "ginkgo")
    lap_map(out / "race-laps.png", "ginkgo", {"PPO": film["path_xy"]})

Each file is written whole under a temporary name and renamed into place (`pgmj.video.export_video`,
`pgmj.training.files.atomic_write_bytes`).
"""

from pathlib import Path

RACE_TASK = "f1tenth/race"
BASELINE = "scripted"  # ``pgmj video``'s scripted race driver: `pgmj.drivers.BASELINE`, the best classical racer


# the race's GIFs: the painted track's edges and racing line make each frame cost 5-6x a lane frame's (3 s at 320 px
# wide came to 0.61 MB a GIF, measured at e8a39f4); 2 s at 213 px (every 3rd pixel of the 640-wide film) keep the
# published report's files small
RACE_GIF = {"seconds": 2.0, "width": 213}


def film_lap(path, policy: str, track, seed: int = 0, width: int = 640, height: int = 480, start=None,
             progress: bool = False) -> dict:
    """Films one lap of `policy` (``"scripted"``: the baseline; or a training run's folder, on its own task's car)
    on `track` (a benchmark name, a seed or a CSV path) into `path` (.mp4 or .gif), from the follow camera.
    `start`: the race's (e_y m, e_ψ rad) start, else the task's draw from `seed`.

    Returns `pgmj.video.export_video`'s dict, plus ``track``, ``lap_time`` (s, None when the lap is unfinished),
    ``finished``, ``left_track`` (the arc m where the car left it, or None) and ``path_xy``, the rear axle's path
    ((x, y) m, a row a step), which `lap_map` draws.
    """
    from pgmj.video import export_video

    task_kwargs = {"track": track, "laps": 1, **({} if start is None else {"start": list(start)})}
    # a trained run is filmed on its own task's car; its track and laps are this lap's (an override it is told of)
    result = export_video(RACE_TASK if policy == BASELINE else None, Path(path), policy=policy, width=width,
                          height=height, seed=seed, task_kwargs=task_kwargs, progress=progress)
    finished = result["finished"][0]
    laps = result["lap_times"][0]
    return {**result, "track": track, "lap_time": laps[0] if finished and laps else None, "finished": finished,
            "left_track": result["left_track"][0], "path_xy": result["rear_axle_paths"][0]}


def lap_map(path, track, laps: dict, title: str | None = None) -> Path:
    """Draws `laps` ({label: (x, y) path m}) over `track`'s map (its edges, centreline and racing line:
    `pgmj.rendering.figures.laps_on_track`) into the PNG `path`. Returns `path`."""
    from pgmj.rendering.figures import laps_on_track, png
    from pgmj.tasks.race import race_track
    from pgmj.tasks.track import racing_line
    from pgmj.training.files import atomic_write_bytes

    course = race_track(track)
    name = track if isinstance(track, str) else str(track)
    figure = laps_on_track(course.points, course.widths, laps, title or f"{Path(name).stem}: one lap each",
                           racing_line=racing_line(course).points)
    atomic_write_bytes(Path(path), png(figure))
    return Path(path)


def race_films(out, videos, track, policies: dict, seed: int = 0, quick: bool = False) -> dict:
    """One lap of each of `policies` ({label: ``"scripted"`` or a run folder}, e.g. {"best PPO": run, "baseline":
    "scripted"}) on `track` filmed into `videos` (``OUT.name-race-TRACK-LABEL.mp4``, with a short GIF beside it), and
    their laps drawn over the track map (``OUT/race-laps-TRACK.png``). `quick`: 320 x 240 frames, else 640 x 480.

    Returns {"track", "floor": {"from_rest": s, "flying": s}, "map": the PNG's path relative to `out`, "films":
    [one dict a policy: label, policy, link and gif (relative to `out`), lap_time, finished, left_track, frames,
    width, height; or label, policy, error]}: a failed film is reported, and the others still made.
    """
    import os

    from pgmj.drivers.racing_line import track_floor
    from pgmj.study import gifs
    from pgmj.tasks.race import race_track

    out, videos = Path(out), Path(videos)
    videos.mkdir(parents=True, exist_ok=True)
    width, height = (320, 240) if quick else (640, 480)
    stem = Path(str(track)).stem
    films, laps = [], {}
    for label, policy in policies.items():
        slug = "".join(c if c.isalnum() else "-" for c in label.lower())
        path = videos / f"{out.name}-race-{stem}-{slug}.mp4"
        try:
            film = film_lap(path, str(policy), track, seed=seed, width=width, height=height)
            gif = gifs.short_gif(path, path.with_suffix(".gif"), **RACE_GIF)
        except Exception as error:  # noqa: BLE001  (reported in the report, the other films still made)
            films.append({"label": label, "policy": str(policy), "error": f"{type(error).__name__}: {error}"})
            continue
        laps[label] = film["path_xy"]
        films.append({"label": label, "policy": str(policy), "link": os.path.relpath(path, out),
                      "gif": os.path.relpath(gif, out), "lap_time": film["lap_time"], "finished": film["finished"],
                      "left_track": film["left_track"], "frames": film["frames"], "width": width, "height": height})
    figure = lap_map(out / f"race-laps-{stem}.png", track, laps)
    return {"track": str(track), "floor": track_floor(race_track(track)).as_dict(),
            "map": os.path.relpath(figure, out), "films": films}


def report_lines(part) -> list[str]:
    """The report's lines for `race_films`'s result: each lap's film with its time beside the track's floor from
    rest, the GIFs, and the map; none for an absent part."""
    if not part:
        return []
    floor = part["floor"]["from_rest"]
    lines = [f"### One lap of the race on {Path(part['track']).stem}", "",
             f"From rest, filmed from the camera that follows the car: the track's edges white, its centreline dashed"
             f" yellow, the racing line green. The track's floor from rest: {floor:.2f} s.", ""]
    for film in part["films"]:
        if "error" in film:
            lines.append(f"- {film['label']} (`{film['policy']}`): not made ({film['error']})")
            continue
        if film["finished"]:
            lap = f"lapped in {film['lap_time']:.2f} s, {film['lap_time'] / floor:.2f} × the floor"
        elif film["left_track"] is not None:
            lap = f"left the track {film['left_track']:.1f} m along the centreline"
        else:
            lap = "did not finish the lap in the time limit"
        lines.append(f"- [{film['label']}: {lap}]({film['link']}) (`{film['policy']}`), {film['frames']} frames at"
                     f" {film['width']}×{film['height']}")
    gifs = [film for film in part["films"] if film.get("gif")]
    if gifs:
        lines += ["", " ".join(f"![{film['label']}, its first seconds]({film['gif']})" for film in gifs)]
    return lines + ["", f"![each lap over the track map]({part['map']})", ""]
