"""The equations pgmj is checked against: Gym's CartPole (`gym_cartpole`), the kinematic bicycle and
single-track models (`bicycle`), and the F1TENTH car's parameters with its MJCF generator (`vehicle`).

Nothing here imports anything else of pgmj (tests/test_layout.py)."""
