"""common.checks: a table of Rules checked by one function. Each rule's edges are accepted and
the values just past them refused, with the reason said from the rule (written out here by
hand), and the tables of every config class cover every key but the ones checked together."""

from __future__ import annotations

import dataclasses
import math

import pytest

from corridor_rl.common.checks import ConfigError, Rule, check
from corridor_rl.learn.config import (
    CONTROLLER_RULES,
    DQN_RULES,
    HEDGER_RULES,
    SAC_RULES,
    TABULAR_RULES,
    TD3_RULES,
    TEACHER_RULES,
    ControllerConfig,
    DQNConfig,
    HedgerConfig,
    SACConfig,
    TabularConfig,
    TD3Config,
    TeacherConfig,
)
from corridor_rl.run.config import EVAL_RULES, SCHEDULE_RULES, EvalConfig, ScheduleConfig
from corridor_rl.run.tune.config import SUBMIT_RULES, TUNE_RULES, SubmitConfig, TuneConfig
from corridor_rl.sim.config import ENV_RULES, EnvConfig

CASES = [
    # rule, accepted, refused, reason
    (
        Rule(low=0, high=1, closed="right"),
        [1e-300, 0.5, 1, 1.0],
        [0, -1, 1.0001, math.nan],
        "must be in (0, 1]",
    ),
    (Rule(low=0, high=1, closed="left"), [0, 0.999], [1, -0.1, math.inf], "must be in [0, 1)"),
    (Rule(low=0, high=1), [0, 1], [-1e-9, 1.5], "must be in [0, 1]"),
    (Rule(low=0, high=1, closed="neither"), [1e-9], [0, 1], "must be in (0, 1)"),
    (Rule(low=0, closed="right"), [1e-300, 1e300], [0, -2, "1"], "must be > 0"),
    (Rule(low=0), [0, 3.5], [-0.1], "must be >= 0"),
    (Rule(high=10, closed="left"), [9.9], [10], "must be < 10"),
    (Rule("int", low=1), [1, 10**9], [0, 1.0, True, "2"], "must be an integer >= 1"),
    (Rule("int", low=1, null=True), [None, 1], [0], "must be null or an integer >= 1"),
    (Rule("str", choices=("a", "b")), ["a", "b"], ["c", 1, None], "must be one of a, b"),
    (Rule(), [0, -1e300], [math.nan, None, "x"], "must be a finite number"),
    (
        Rule("int", low=1, form="list"),
        [[1], [2, 3]],
        [[], [0], 1, [1.5]],
        "must be a non-empty list, each an integer >= 1",
    ),
    (
        Rule(low=0, closed="right", form="one_or_list"),
        [0.06, [0.1, 0.2, 0.3, 0.4]],
        [0, [], [0.1, 0], "0.1"],
        "must be > 0, or a non-empty list of such values",
    ),
    (
        Rule("int", low=5, note="4 inputs + intercept"),
        [5],
        [4],
        "must be an integer >= 5 (4 inputs + intercept)",
    ),
    (Rule("any", test=bool, reason="is empty"), [{"a": 1}], [{}], "is empty"),
]


@pytest.mark.parametrize(("rule", "good", "bad", "reason"), CASES)
def test_a_rule_takes_its_range_and_refuses_past_it(rule, good, bad, reason):
    for value in good:
        check({"k": value}, {"k": rule}, "g.")
    for value in bad:
        with pytest.raises(ConfigError) as err:
            check({"k": value}, {"k": rule}, "g.")
        shown = "nan" if value is math.nan else repr(value)
        message = str(err.value)
        assert message.startswith(f"g.k={shown}: "), message
        # A number rule says so first of a value that is no finite number.
        real = (
            isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)
        )
        if (
            rule.kind == "number"
            and not real
            and not isinstance(value, list)
            and "finite" not in reason
        ):
            assert message.endswith(reason.replace("must be ", "must be a finite number ", 1))
        else:
            assert message.endswith(reason), message


def test_a_bound_set_by_another_key_is_read_after_that_key_is_checked():
    rules = {
        "r": Rule(low=0, closed="right"),
        "w": Rule(low=lambda c: 2 * c.r, closed="right", reason=lambda c: f"> 2r = {2 * c.r}"),
    }
    check({"r": 1.0, "w": 2.5}, rules)
    with pytest.raises(ConfigError, match=r"^w=2.0: > 2r = 2.0$"):
        check({"r": 1.0, "w": 2.0}, rules)
    with pytest.raises(ConfigError, match=r"^r=-1.0: must be > 0$"):  # r first: w's bound unused
        check({"r": -1.0, "w": 2.0}, rules)


# The keys each class checks together with others, in code.
TOGETHER = {EnvConfig: {"obstacles"}, HedgerConfig: {"ivh", "q_bounds"}}


@pytest.mark.parametrize(
    ("schema", "rules"),
    [
        (HedgerConfig, HEDGER_RULES),
        (TabularConfig, TABULAR_RULES),
        (ControllerConfig, CONTROLLER_RULES),
        (TeacherConfig, TEACHER_RULES),
        (DQNConfig, DQN_RULES),
        (SACConfig, SAC_RULES),
        (TD3Config, TD3_RULES),
        (ScheduleConfig, SCHEDULE_RULES),
        (EvalConfig, EVAL_RULES),
        (EnvConfig, ENV_RULES),
        (SubmitConfig, SUBMIT_RULES),
    ],
)
def test_every_key_of_a_config_has_its_rule(schema, rules):
    keys = {f.name for f in dataclasses.fields(schema)}
    assert set(rules) <= keys
    assert keys - set(rules) <= TOGETHER.get(schema, set()), keys - set(rules)
    schema()  # the defaults pass their own rules


def test_the_search_settings_have_their_rules():
    unchecked = {"storage", "study_name", "out", "seed", "baseline", "enqueue", "overrides"}
    unchecked |= {"tasks", "progress", "plots", "submit"}  # OmegaConf types; enqueue, tasks later
    assert {f.name for f in dataclasses.fields(TuneConfig)} - set(TUNE_RULES) == unchecked
    with pytest.raises(ConfigError, match=r"^tune.stages=\[3, 2\]: must be a rising list"):
        TuneConfig(stages=[3, 2], space={"agent.alpha": {}})
