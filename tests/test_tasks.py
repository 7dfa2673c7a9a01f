"""Tests for the task table (toolanalogy_envs/registration.py) and its lookup (tasks.py)."""

from __future__ import annotations

import gymnasium as gym
import pytest

import toolanalogy_envs as te
from toolanalogy_envs.errors import UnknownNameError
from toolanalogy_envs.registration import TASKS, task_spec
from toolanalogy_reasoner.errors import (
    BaselineError,
    BenchError,
    PipelineError,
    SuggestError,
    UnknownTaskError,
)
from toolanalogy_reasoner.tasks import lookup_task


@pytest.mark.parametrize("spec", TASKS, ids=lambda s: s.name)
def test_each_task_spec_agrees_with_its_registered_env_class(spec):
    env_cls = gym.spec(spec.env_id).entry_point
    module, name = spec.entry_point.split(":")
    assert env_cls == spec.entry_point
    cls = getattr(__import__(module, fromlist=[name]), name)
    assert (cls.task_name, cls.source_tool, cls.robot) == (spec.name, spec.source_tool,
                                                           spec.robot)
    assert gym.spec(spec.env_id).max_episode_steps == spec.max_episode_steps
    assert spec.source_tool in te.tool_names(task=spec.name, role="source")


def test_a_task_is_found_by_name_or_env_id_and_an_unknown_one_lists_both():
    assert task_spec("pull") is task_spec("ToolPull-v0")
    assert te.TASK_ENV_IDS == {s.name: s.env_id for s in TASKS}
    with pytest.raises(UnknownNameError, match="valid tasks are: pull, scoop, reach, ToolPull"):
        task_spec("push")


def test_the_reasoner_raises_one_error_type_for_an_unknown_task_that_every_stage_catches():
    with pytest.raises(UnknownTaskError) as info:
        lookup_task("push")
    for kind in (UnknownNameError, SuggestError, BaselineError, PipelineError, BenchError,
                 ValueError):
        assert isinstance(info.value, kind)
    assert "pull, scoop, reach" in str(info.value)
