"""The race trained on its train tracks: an ``env_wrapper`` that draws one of them at each episode's start.

    pgmj train --task f1tenth/race --agent ppo:race --out runs/race     # uses it unless --task-kwargs names a track

`train_tracks` wraps a race's dm_env environment so that each reset first draws a track of
`pgmj.tasks.race.TRAIN_TRACKS` from the task's RandomState, which the loop seeds with the episode's seed
(`pgmj.training.adapters.DmEnvironment.reset`): the same run gets the same tracks, a resumed run too, and a
policy never sees the held-out `TEST_TRACKS`. The track changes only the task's rules (its Frenet frame,
edges, progress and laps); the floor's paint stays the first track's, which the policy does not observe (a
LiDAR race sees its walls, so it is refused).

When the race task itself draws a train track (``track="train"``, issue 33), this wrapper gives way to it:
``pgmj train`` then passes that task argument instead (`pgmj.training.train_command`).
"""

from pgmj.tasks.race import TRAIN_TRACKS, race_track

WRAPPER = "pgmj.training.race_tracks:train_tracks"


class TrainTracks:
    """A race environment whose every reset draws a train track (see the module); otherwise the race itself."""

    def __init__(self, env):
        if getattr(env.task, "lidar", 0):
            raise ValueError("train_tracks swaps the track under the car's LiDAR walls; train a LiDAR race on one "
                             "track (--task-kwargs '{\"track\": NAME}')")
        self.env, self.task = env, env.task
        self.tracks = [race_track(name) for name in TRAIN_TRACKS]
        self.track_names = TRAIN_TRACKS

    def __getattr__(self, name):  # step, action_spec, observation_spec, physics, step_limit, ...
        return getattr(self.env, name)

    def reset(self):
        self.task.track = self.tracks[self.task.random.randint(len(self.tracks))]
        return self.env.reset()


def train_tracks(env) -> TrainTracks:
    """``--env-wrapper pgmj.training.race_tracks:train_tracks``: a race on its train tracks."""
    return TrainTracks(env)
