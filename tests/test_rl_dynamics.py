"""Tests for dynamics.py: Pinocchio's model of the Menagerie Panda against MuJoCo's."""

from __future__ import annotations

import gymnasium as gym
import mujoco
import numpy as np
import pytest

import toolanalogy_envs  # noqa: F401  (registers the envs)
from toolanalogy_envs.dynamics import panda_dynamics, pinocchio_model
from toolanalogy_envs.errors import ToolAnalogyError
from toolanalogy_envs.robots import robot_spec


def _random_states(model: mujoco.MjModel, n: int, seed: int) -> list[tuple[np.ndarray, ...]]:
    rng = np.random.default_rng(seed)
    lo, hi = model.jnt_range[:, 0], model.jnt_range[:, 1]
    return [(rng.uniform(lo, hi), rng.normal(size=model.nv), rng.normal(size=model.nv))
            for _ in range(n)]


def _mj_inverse(model, q, v, a) -> np.ndarray:
    data = mujoco.MjData(model)
    data.qpos[:], data.qvel[:], data.qacc[:] = q, v, a
    mujoco.mj_inverse(model, data)
    return data.qfrc_inverse.copy()


def test_inverse_dynamics_matches_mj_inverse_on_the_menagerie_panda():
    model = robot_spec("panda").compile()
    model.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONSTRAINT  # no finger coupling
    dyn = panda_dynamics(model)
    assert dyn.nv == model.nv == 9
    for q, v, a in _random_states(model, 5, seed=0):
        expected = _mj_inverse(model, q, v, a)
        tau = dyn.inverse_dynamics(q, v, a)
        np.testing.assert_allclose(tau, expected, rtol=1e-9, atol=1e-9)
        assert np.abs(expected).max() > 1.0  # a real load, not a trivial zero


def test_gravity_torques_hold_the_arm_still_in_mujoco():
    model = robot_spec("panda").compile()
    dyn = panda_dynamics(model)
    q = np.array([0.3, -0.5, 0.2, -2.0, 0.1, 1.6, 0.7, 0.02, 0.02])
    data = mujoco.MjData(model)
    data.qpos[:] = q
    mujoco.mj_forward(model, data)
    np.testing.assert_allclose(dyn.gravity_torques(q), data.qfrc_bias, atol=1e-9)


def test_the_model_of_a_task_scene_is_the_same_arm():
    # A scene model (table, puck, tool, gravity compensation) holds the same arm.
    scene = gym.make("ToolPull-v0").unwrapped.model
    arm = robot_spec("panda").compile()
    q = np.array([0.1, 0.4, -0.2, -1.9, 0.3, 1.8, -0.4, 0.03, 0.03])
    np.testing.assert_allclose(panda_dynamics(scene).gravity_torques(q),
                               panda_dynamics(arm).gravity_torques(q), atol=1e-9)


def test_a_held_load_is_fitted_from_static_torques():
    spec = robot_spec("panda")
    load = spec.body("hand").add_body(name="load", pos=[0.02, 0.01, 0.15])
    load.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, size=[0.02, 0.02, 0.03], mass=0.7,
                  contype=0, conaffinity=0)
    loaded = spec.compile()
    loaded.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONSTRAINT
    dyn = panda_dynamics()  # the arm without the load
    states = _random_states(loaded, 4, seed=1)
    qs = [q for q, _, _ in states]
    torques = [_mj_inverse(loaded, q, np.zeros(9), np.zeros(9)) for q in qs]
    fit = dyn.fit_payload(qs, torques)
    data = mujoco.MjData(loaded)
    mujoco.mj_forward(loaded, data)
    link7, body = loaded.body("link7").id, loaded.body("load").id
    com = data.xmat[link7].reshape(3, 3).T @ (data.xipos[body] - data.xpos[link7])
    assert fit.mass == pytest.approx(0.7, abs=1e-9)
    np.testing.assert_allclose(fit.com, com, atol=1e-9)
    assert fit.residual < 1e-9
    unloaded = dyn.fit_payload(qs, [dyn.gravity_torques(q) for q in qs])
    assert abs(unloaded.mass) < 1e-9
    with pytest.raises(ToolAnalogyError, match="at least 2 poses"):
        dyn.fit_payload(qs[:1], torques[:1])


def test_free_joints_are_refused():
    model = robot_spec("spot_arm").compile()
    with pytest.raises(ToolAnalogyError, match="hinge or a slide"):
        pinocchio_model(model, "body")
