"""The goal table every check uses: PASS/FAIL per goal, exit 1 on any failure."""

import math

import pytest

from pgmj.checks.goals import Goal, exit_status, format_verdicts, judge, to_json


GOALS = (Goal("err", "max error", "<=", 1e-6, "rad"), Goal("share", "same step", ">=", 1.0))


def test_passing_and_failing_goals():
    assert exit_status(judge(GOALS, {"err": 3e-7, "share": 1.0})) == 0
    assert exit_status(judge(GOALS, {"err": 2e-6, "share": 1.0})) == 1
    assert exit_status(judge(GOALS, {"err": 3e-7, "share": 0.99})) == 1


@pytest.mark.parametrize("bad", [None, math.nan, math.inf])
def test_missing_or_non_finite_figures_fail(bad):
    measured = {"share": 1.0}
    if bad is not None:
        measured["err"] = bad
    verdicts = judge(GOALS, measured)
    assert [v.word for v in verdicts] == ["FAIL", "PASS"]
    assert exit_status(verdicts) == 1


def test_no_goal_is_no_check():
    assert exit_status([]) == 1


def test_table_and_json():
    verdicts = judge(GOALS, {"err": 2e-6, "share": 1.0})
    table = format_verdicts(verdicts, "Cart-pole")
    assert "| max error | 2e-06 rad | <= 1e-06 rad | FAIL |" in table
    assert "1 of 2 goals PASS, 1 FAIL" in table
    assert [row["passed"] for row in to_json(verdicts)] == [False, True]


def test_bad_goal_declarations():
    with pytest.raises(ValueError, match="sense"):
        Goal("x", "x", "<", 1.0)
    with pytest.raises(ValueError, match="unique"):
        judge((GOALS[0], GOALS[0]), {})


def test_recording_collects_the_verdicts_of_every_judge_inside_the_block():
    from pgmj.checks.goals import from_json, recording

    judge(GOALS, {"err": 1.0})  # outside: not recorded
    with recording() as verdicts:
        judge(GOALS, {"err": 3e-7, "share": 1.0})
        judge(GOALS[:1], {"err": 2e-6})
    assert [v.word for v in verdicts] == ["PASS", "PASS", "FAIL"]
    assert [v.word for v in from_json(to_json(verdicts))] == ["PASS", "PASS", "FAIL"]
    assert format_verdicts(from_json(to_json(verdicts))) == format_verdicts(verdicts)


def test_recording_keeps_every_figure_a_judge_was_given_goal_or_not():
    from pgmj.checks.goals import recording

    with recording() as verdicts:
        judge(GOALS[:1], {"err": 3e-7, "slip.ks_limit": 0.14})
        judge(GOALS[:1], {"err": 2e-6})  # a later figure of the same name replaces the earlier
    assert verdicts.figures == {"err": 2e-6, "slip.ks_limit": 0.14}
    judge(GOALS[:1], {"outside": 1.0})
    assert "outside" not in verdicts.figures
