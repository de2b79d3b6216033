"""dm_env's own contract test (`dm_env.test_utils.EnvironmentTestMixin`) on every pgmj task, through the step
that every face of a task calls (`pgmj.tasks.base.Environment.transition`)."""

import unittest

from dm_env import test_utils

from pgmj.tasks import all_tasks, load


def _case(domain, task):
    class Case(test_utils.EnvironmentTestMixin, unittest.TestCase):
        def make_object_under_test(self):
            return load(domain, task, task_kwargs={"random": 0, "time_limit": 0.5})

    Case.__name__ = Case.__qualname__ = f"Test_{domain}_{task}_MeetsDmEnvsContract"
    return Case


for _domain, _task in all_tasks():
    globals()[f"Test_{_domain}_{_task}"] = _case(_domain, _task)
