"""Tests that the concavities deciding a task survive convex decomposition (collision.py).

MuJoCo collides convex pieces only, so a mesh tool's hollows exist in the simulation only if
CoACD's hulls leave them open. Each test drops or drags a task object into a zoo mesh's
concavity in a bare scene (floor, tool, object) and checks that it stays there; each has a
control in which the same mesh collides as one convex hull, where it cannot.
"""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np
import pytest

import toolanalogy_envs as te
from toolanalogy_envs.assembly import CollisionShape
from toolanalogy_envs.scene import add_tool_body


def _as_one_hull(tool: te.Tool) -> te.Tool:
    """The tool colliding as the convex hull of its whole mesh (a decomposition that failed)."""
    hull = np.asarray(tool.mesh.convex_hull.vertices)
    shape = CollisionShape("mesh", (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0), hull)
    return dataclasses.replace(tool, primitives=(shape,), name=f"{tool.name}_hull")


def _scene(tool: te.Tool, mocap: bool = False) -> mujoco.MjSpec:
    spec = mujoco.MjSpec()
    spec.option.timestep = 0.002
    spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    spec.worldbody.add_geom(name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[2, 2, 0.1],
                            friction=[0.6, 0.005, 0.0001])
    body = add_tool_body(spec, tool, pos=(0.0, 0.0, tool.rest_height()), free=False)
    body.mocap = mocap
    return spec


def _add_free(spec: mujoco.MjSpec, name: str, geom: dict, pos) -> None:
    body = spec.worldbody.add_body(name=name, pos=list(pos))
    body.add_freejoint()
    body.add_geom(name=name, **geom)


def _simulate(model: mujoco.MjModel, data: mujoco.MjData, seconds: float, step=None) -> None:
    for i in range(int(round(seconds / model.opt.timestep))):
        if step is not None:
            step(i * model.opt.timestep)
        mujoco.mj_step(model, data)


# ----------------------------------------------------------------------------- a spoon's bowl
def _drop_candy(tool: te.Tool) -> tuple[np.ndarray, np.ndarray]:
    """Drop a 1.4 cm, 2 g candy 3 cm above the middle of the spoon's bowl; (start, end) (3,)."""
    points = tool.mesh.vertices
    rim = points[points[:, 2] > tool.mesh.bounds[1, 2] - 0.003]  # the bowl's rim is its top
    middle = 0.5 * (rim[:, :2].min(axis=0) + rim[:, :2].max(axis=0))
    centre = np.array([*middle, tool.mesh.bounds[1, 2] + 0.03])
    spec = _scene(tool)
    _add_free(spec, "candy", dict(type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[0.007, 0, 0],
                                  mass=0.002, friction=[0.6, 0.005, 0.0001]),
              centre + (0.0, 0.0, tool.rest_height()))
    model = spec.compile()
    model.dof_damping[3:6] = 5e-7  # the scoop scene's rolling resistance
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    start = data.xpos[model.body("candy").id].copy()
    _simulate(model, data, 1.5)
    return start, data.xpos[model.body("candy").id].copy()


def test_a_candy_dropped_into_a_mesh_spoons_bowl_stays_in_it():
    tool = te.make_tool("zoo_spoon")
    assert not tool.primitives  # a plain mesh: its collision comes from convex decomposition
    start, end = _drop_candy(tool)
    assert np.linalg.norm(end[:2] - start[:2]) < 0.02  # [m] it stayed in the 5 cm wide bowl
    assert 0.007 + 0.002 < end[2] < tool.mesh.bounds[1, 2] + tool.rest_height()  # above the floor


def test_a_candy_rolls_off_the_same_spoon_collided_as_one_hull():
    start, end = _drop_candy(_as_one_hull(te.make_tool("zoo_spoon")))
    # The hull's top is the rim's plane: the candy lands on it, not in a bowl, and rolls away
    # or stays at rim height.
    assert np.linalg.norm(end[:2] - start[:2]) > 0.02 or end[2] > 0.02


# ----------------------------------------------------------------------------- a hook's crook
def _drag_puck(tool: te.Tool, inside: np.ndarray) -> tuple[float, float]:
    """Put a puck (7 cm, 50 g) at ``inside`` (tool frame xy) and drag the hook 30 cm along -x at
    0.2 m/s; returns the puck's travel [m] and how far it moved relative to the hook [m]."""
    spec = _scene(tool, mocap=True)
    _add_free(spec, "puck", dict(type=mujoco.mjtGeom.mjGEOM_CYLINDER, size=[0.035, 0.0125, 0],
                                 mass=0.05, friction=[0.3, 0.005, 0.0001]),
              (inside[0], inside[1], 0.0125))
    model = spec.compile()
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    puck = model.body("puck").id
    start = data.xpos[puck].copy()
    z = tool.rest_height()

    def move(t: float) -> None:
        data.mocap_pos[0] = (-0.2 * min(t, 1.5), 0.0, z)

    _simulate(model, data, 1.8, move)
    end = data.xpos[puck].copy()
    hook_travel = np.array([-0.3, 0.0])
    return float(np.linalg.norm(end[:2] - start[:2])), float(
        np.linalg.norm((end[:2] - start[:2]) - hook_travel))


def test_a_puck_inside_a_mesh_hooks_crook_stays_in_it_while_the_hook_is_pulled():
    tool = te.make_tool("zoo_j_hook")  # 6 cm crook radius at x = 0.55 m, opening back along -x
    travel, slip = _drag_puck(tool, np.array([0.56, 0.06]))
    assert travel > 0.25  # [m] of the hook's 0.3
    assert slip < 0.05  # [m] it stayed in the crook


def test_the_puck_cannot_sit_in_the_crook_of_the_hook_collided_as_one_hull():
    # The hull covers the crook: the puck starts inside the hull and is thrown out of it.
    travel, slip = _drag_puck(_as_one_hull(te.make_tool("zoo_j_hook")), np.array([0.56, 0.06]))
    assert slip > 0.05


# ----------------------------------------------------------------------------- a crate's cavity
def _drop_ball(tool: te.Tool) -> float:
    """Drop a 5 cm, 0.2 kg ball into the middle of the crate from above its rim; its final
    height [m]."""
    spec = _scene(tool)
    height = tool.mesh.bounds[1, 2] + tool.rest_height()
    _add_free(spec, "ball", dict(type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[0.025, 0, 0],
                                 mass=0.2, friction=[0.6, 0.005, 0.0001]),
              (0.0, 0.0, height + 0.05))
    model = spec.compile()
    data = mujoco.MjData(model)
    _simulate(model, data, 1.5)
    return float(data.xpos[model.body("ball").id][2])


def test_a_hollow_crate_mesh_keeps_its_cavity():
    tool = te.make_tool("zoo_open_crate")  # 25 cm high, a 1.5 cm floor
    end = _drop_ball(tool)
    assert end < 0.015 + 0.025 + 0.01  # [m] on the crate's floor, inside


def test_the_crate_collided_as_one_hull_holds_the_ball_on_top():
    tool = _as_one_hull(te.make_tool("zoo_open_crate"))
    assert _drop_ball(tool) > 0.25


@pytest.mark.parametrize("name", ["zoo_spoon", "zoo_j_hook", "zoo_open_crate"])
def test_the_hulls_lie_on_the_mesh(name):
    # Convex pieces that bulge beyond the surface would grip, catch or carry what the real
    # object does not: every hull vertex lies within a few millimetres of the mesh.
    tool = te.make_tool(name)
    import trimesh

    vertices = np.vstack([s.vertices for s in tool.collision_shapes()])
    _, distance, _ = trimesh.proximity.closest_point(tool.mesh, vertices)
    assert distance.max() < 0.004, distance.max()
