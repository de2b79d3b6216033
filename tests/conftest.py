"""Test-session set-up: the headless GL default before any test module imports dm_control directly.

Some tests import dm_control or mujoco before pgmj (to compare with dm_control's
own suite); pgmj.tasks would otherwise come second and dm_control would try GLFW
and warn that there is no DISPLAY. This is what `pgmj.tasks` does on its import.
"""

from pgmj.rendering import backend as gl_backend

gl_backend.prefer_headless()
