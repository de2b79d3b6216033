"""pgmj ships its type hints (PEP 561's py.typed, in the package data) and its public API has them: `pgmj.load`,
the Gymnasium ids' constructor (`TaskEnv`: domain, task, render_mode, render_kwargs, the task's kwargs) and
wrapper, and every public function of `pgmj.reference`."""

import importlib
import inspect
import pathlib
import tomllib

import pytest

import pgmj
from pgmj.tasks import gym_env, gym_ids

REPO = pathlib.Path(__file__).resolve().parents[1]
REFERENCE_MODULES = ("bicycle", "gym_cartpole", "limit", "rk4", "single_track", "vehicle")


def _unannotated(function) -> list:
    signature = inspect.signature(function)
    missing = [name for name, parameter in signature.parameters.items()
               if name not in ("self", "cls") and parameter.annotation is inspect.Parameter.empty]
    if signature.return_annotation is inspect.Signature.empty and function.__name__ != "__init__":
        missing.append("return")
    return missing


def _public_functions():
    for name in REFERENCE_MODULES:
        module = importlib.import_module(f"pgmj.reference.{name}")
        for attribute, value in vars(module).items():
            if attribute.startswith("_") or getattr(value, "__module__", None) != module.__name__:
                continue
            if inspect.isfunction(value):
                yield f"pgmj.reference.{name}.{attribute}", value
            elif inspect.isclass(value):
                for method_name, method in vars(value).items():
                    if inspect.isfunction(method) and not method_name.startswith("_"):
                        yield f"pgmj.reference.{name}.{attribute}.{method_name}", method
    yield "pgmj.load", pgmj.load
    yield "pgmj.tasks.all_tasks", pgmj.tasks.all_tasks
    yield "TaskEnv.__init__", gym_env.TaskEnv.__init__
    for method in ("reset", "step", "render", "close"):
        yield f"TaskEnv.{method}", getattr(gym_env.TaskEnv, method)
    yield "NormalizedAction.action", gym_ids.NormalizedAction.action


@pytest.mark.parametrize("name, function", list(_public_functions()), ids=lambda value: value if isinstance(value, str) else "")
def test_the_public_api_is_annotated(name, function):
    assert not _unannotated(function), f"{name}: no annotation on {', '.join(_unannotated(function))}"


def test_py_typed_is_in_the_package_and_its_package_data():
    assert (pathlib.Path(pgmj.__file__).parent / "py.typed").is_file()
    package_data = tomllib.loads((REPO / "pyproject.toml").read_text())["tool"]["setuptools"]["package-data"]
    assert "py.typed" in package_data["pgmj"]


def test_the_loads_annotations_resolve():
    hints = inspect.get_annotations(pgmj.tasks.load, eval_str=True)
    import dm_env

    assert hints["return"] is dm_env.Environment
