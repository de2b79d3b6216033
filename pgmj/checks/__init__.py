"""``pgmj validate cartpole | car | video``: the MJCF models and the videos against their references.

Each check is a module here with ``add_arguments(parser)``, ``run(args)`` and its goal table
``GOALS`` (`pgmj.checks.goals`). ``run`` prints every goal beside its measured figure with
PASS or FAIL and returns the exit status, which ``pgmj validate`` passes on: 0 only when every
goal passed, 1 otherwise.

| check    | module                  | reference                                   |
|----------|-------------------------|---------------------------------------------|
| cartpole | pgmj.checks.cartpole  | Gym's CartPole equations, RK4 at 1e-4 s      |
| car      | pgmj.checks.car       | kinematic bicycle and dynamic single-track  |
| video    | pgmj.checks.video     | poses extracted from decoded video frames   |
"""

import importlib
import importlib.util

CHECKS = (
    ("cartpole", "the MJCF cart-pole against Gym's analytic equations"),
    ("car", "the MJCF F1TENTH car against the bicycle models"),
    ("video", "poses extracted from rendered videos against the simulator and the bicycle"),
)


def add_arguments(parser):
    checks = parser.add_subparsers(dest="check", metavar="CHECK", parser_class=type(parser))
    checks.required = True
    for name, help_text in CHECKS:
        module_name = f"pgmj.checks.{name}"
        if importlib.util.find_spec(module_name) is None:
            continue
        module = importlib.import_module(module_name)
        sub = checks.add_parser(name, help=help_text, description=help_text)
        module.add_arguments(sub)
        sub.set_defaults(_run=module.run, _prog=sub.prog)


def run(args):
    return args._run(args)
