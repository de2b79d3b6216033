"""A newcomer's first contact: import pgmj does no work, the CLI answers fast, pgmj doctor tells the truth."""

import os
import subprocess
import sys
import time

import pytest

HEADLESS = {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "PYOPENGL_PLATFORM", "DISPLAY",
                                                             "WAYLAND_DISPLAY")}


def _python(code, env=None, timeout=180):
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          env=HEADLESS if env is None else env, timeout=timeout)


def test_import_pgmj_changes_nothing_and_imports_no_simulator_or_torch():
    # gymnasium itself sets PYGAME_HIDE_SUPPORT_PROMPT at import: the snapshot is taken after it
    result = _python("import os, sys, gymnasium; before = dict(os.environ); import pgmj; "
                     "print(dict(os.environ) == before, sorted(m for m in ('mujoco', 'dm_control', 'torch', 'OpenGL')"
                     " if m in sys.modules))")
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == "True []", result.stdout


def test_import_pgmj_costs_little_beyond_gymnasium():
    code = ("import time; t0 = time.perf_counter(); import gymnasium; t1 = time.perf_counter(); "
            "import pgmj; t2 = time.perf_counter(); print(t2 - t1)")
    extra = min(float(_python(code).stdout) for _ in range(3))
    assert extra < 0.5, f"import pgmj took {extra:.3f} s beyond gymnasium"


def test_help_imports_no_command_module():
    result = _python("import sys; from pgmj import cli; cli.build_parser([])\n"
                     "print(sorted(m for m in sys.modules if m.startswith(('pgmj.training', 'pgmj.study', 'torch'))))")
    assert result.stdout.strip() == "[]", result.stdout
    start = time.perf_counter()
    help_run = subprocess.run([sys.executable, "-m", "pgmj.cli", "--help"], capture_output=True, text=True,
                              env=HEADLESS, timeout=60)
    assert help_run.returncode == 0 and "doctor" in help_run.stdout
    assert time.perf_counter() - start < 30  # the <= 1 s goal is measured in the README, not asserted here


def test_gymnasium_module_prefix_registers_without_import_pgmj():
    result = _python("import gymnasium; env = gymnasium.make('pgmj:pgmj/CartPole-v1'); "
                     "print(env.reset(seed=0)[0].shape)")
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == "(4,)"


def test_loading_a_task_headless_gives_no_glfw_warning():
    result = _python("import pgmj; env = pgmj.load('cartpole', 'balance'); env.reset(); print('ok')")
    assert result.returncode == 0 and result.stdout.strip() == "ok", result.stderr
    assert "GLFW" not in result.stderr and "DISPLAY" not in result.stderr, result.stderr


def test_doctor_reports_the_working_backend_and_exits_0():
    result = subprocess.run([sys.executable, "-m", "pgmj.cli", "doctor"], capture_output=True, text=True,
                            env=HEADLESS, timeout=180)
    assert result.returncode == 0, result.stdout + result.stderr
    assert "render           OK with MUJOCO_GL=egl" in result.stdout
    for word in ("mujoco", "torch threads", "ray", "tensorboard", "moviepy", "stable-baselines3"):
        assert word in result.stdout


def test_doctor_names_the_install_command_of_an_absent_moviepy_or_sb3(monkeypatch, capsys):
    import importlib.util

    from pgmj import doctor

    real_find_spec = importlib.util.find_spec
    monkeypatch.setattr(doctor, "render_problem", lambda: None)
    monkeypatch.setattr(doctor.importlib.util, "find_spec",
                        lambda name, *args: None if name in ("moviepy", "stable_baselines3") else real_find_spec(name, *args))
    assert doctor.run(None) == 0
    lines = {line.split()[0]: line for line in capsys.readouterr().out.splitlines() if line.startswith("  ")}
    print(lines["moviepy"], lines["stable-baselines3"], sep="\n")
    assert "absent: pip install 'pgmj[video]'" in lines["moviepy"] and "RecordVideo" in lines["moviepy"]
    assert "absent: pip install stable-baselines3" in lines["stable-baselines3"]


def test_doctor_exits_1_and_names_the_install_command_without_egl():
    from pgmj.rendering import backend as gl_backend

    if gl_backend.osmesa_problem() is None:
        pytest.skip("libosmesa6 is installed: OSMesa would render")
    env = dict(HEADLESS, __EGL_VENDOR_LIBRARY_FILENAMES="/nonexistent.json")  # libglvnd finds no EGL device
    result = subprocess.run([sys.executable, "-m", "pgmj.cli", "doctor"], capture_output=True, text=True,
                            env=env, timeout=180)
    assert result.returncode == 1, result.stdout + result.stderr
    assert "render           FAILED" in result.stdout
    assert "apt-get install libegl1 libgl1-mesa-dri" in result.stdout
    assert "apt-get install libosmesa6" in result.stdout
    assert "Traceback" not in result.stderr


@pytest.mark.parametrize("name, hint", [
    ("pgmj/F1TenthRace-v0", "pgmj/F1TenthRace-v0 is the Gymnasium id of the task f1tenth/race "
                            "(pgmj train takes the id as gym:pgmj/F1TenthRace-v0)"),
    ("pgmj/F1TenthRaceNormalized-v0", "the task f1tenth/race (pgmj train takes the id as "
                                      "gym:pgmj/F1TenthRaceNormalized-v0)"),
    ("CartPole-v1", "CartPole-v1 is a Gymnasium id (pgmj train takes it as gym:CartPole-v1)"),
])
def test_a_gymnasium_id_given_as_a_task_is_refused_with_the_task_and_the_gym_prefix(name, hint):
    from pgmj.tasks import parse_task

    with pytest.raises(ValueError) as error:
        parse_task(name)
    print(error.value)
    assert hint in str(error.value) and str(error.value).count(". ") == 0


def test_an_unknown_domain_that_is_no_gymnasium_id_gets_no_hint():
    from pgmj.tasks import parse_task

    with pytest.raises(ValueError, match=r"^unknown domain 'foo'; valid domains: bicycle, cartpole, f1tenth$"):
        parse_task("foo/bar")


def test_pgmj_train_refuses_the_race_id_as_a_task_in_one_sentence_naming_gym_and_the_task(tmp_path):
    result = subprocess.run([sys.executable, "-m", "pgmj.cli", "train", "--task", "pgmj/F1TenthRace-v0",
                             "--out", str(tmp_path / "run")], capture_output=True, text=True, env=HEADLESS,
                            timeout=120)
    assert result.returncode == 2 and "Traceback" not in result.stderr
    assert "gym:pgmj/F1TenthRace-v0" in result.stderr and "f1tenth/race" in result.stderr
    assert not (tmp_path / "run").exists()
