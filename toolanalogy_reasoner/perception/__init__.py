"""Perception of a novel object: a single depth view, symmetry completion, mass from torques.

The reasoner meets a candidate object the way the paper's robot does: it sees it once through a
depth camera in the task scene, and it weighs it by lifting it and reading its joint torques.
Nothing here reads the object's mass, dimensions or label from the library's metadata; the
functions take the object only to put it into the simulated scene.

- :func:`observe_object` renders a depth image in the task scene and returns the object's
  partial, single-view point cloud (world frame) with the camera that saw it.
- :func:`complete_symmetric` adds the mirror image of that cloud through an estimated vertical
  symmetry plane (optional).
- :func:`estimate_mass` lifts the object with the Panda and turns the joint torques into a
  payload wrench and a mass.

Example::

    from toolanalogy_reasoner.perception import complete_symmetric, estimate_mass, observe_object

    obs = observe_object("pull", "walking_cane", seed=0)
    full = complete_symmetric(obs)          # obs.points plus their reflection
    mass = estimate_mass("pull", "walking_cane", seed=0)
    print(obs.points.shape, full.points.shape, mass.kg, mass.saturated, mass.lifted)
"""

from toolanalogy_envs.weighing import WeighingEnv
from toolanalogy_reasoner.perception.completion import SymmetryCompletion, complete_symmetric
from toolanalogy_reasoner.perception.mass import MassEstimate, estimate_mass
from toolanalogy_reasoner.perception.observe import (
    CameraPose,
    ObjectNotObservedError,
    Observation,
    PerceptionError,
    observe,
    observe_object,
)
from toolanalogy_reasoner.perception.scene import (
    CandidateScene,
    LiftPlan,
    LiftRecord,
    SimulatedScene,
)
from toolanalogy_reasoner.perception.sensors import (
    IDEAL,
    REALISTIC,
    DepthNoise,
    Sensing,
    TorqueNoise,
)

__all__ = [
    "IDEAL",
    "REALISTIC",
    "CameraPose",
    "CandidateScene",
    "DepthNoise",
    "LiftPlan",
    "LiftRecord",
    "Sensing",
    "SimulatedScene",
    "TorqueNoise",
    "MassEstimate",
    "ObjectNotObservedError",
    "Observation",
    "PerceptionError",
    "SymmetryCompletion",
    "WeighingEnv",
    "complete_symmetric",
    "estimate_mass",
    "observe",
    "observe_object",
]
