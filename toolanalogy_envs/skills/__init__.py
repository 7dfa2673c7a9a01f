"""Keypoint controllers: one skill per task, driving the robot through its actuators."""

from toolanalogy_envs.skills.base import Skill

__all__ = ["Skill"]
