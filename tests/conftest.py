"""Shared test configuration: offline robots, a private hull cache, and the slow marker."""

from __future__ import annotations

import os
import pathlib

_ROOT = pathlib.Path(__file__).resolve().parents[1]
os.environ.setdefault("MENAGERIE_ROOT", str(_ROOT.parent / "shared" / "menagerie"))
os.environ.setdefault("MUJOCO_GL", "egl")


import pytest  # noqa: E402  (after the environment above, which the imports below need)


@pytest.fixture()
def black_object_scene():
    """A :class:`SimulatedScene` subclass whose candidate returns no depth (a black,
    light-absorbing object): every pixel where it stands in front of the workspace map comes
    back empty, as from a real structured-light sensor. Realistic sensing only."""
    import dataclasses

    import numpy as np

    from toolanalogy_reasoner.perception import SimulatedScene

    class BlackObjectScene(SimulatedScene):
        def capture(self, seed, camera, *, where="task", frames=1):
            f = super().capture(seed, camera, where=where, frames=frames)
            ahead = (f.reference > 0) & (f.depth > 0) & (f.depth < f.reference - 0.004)
            return dataclasses.replace(f, depth=np.where(ahead, 0.0, f.depth))

    return BlackObjectScene
