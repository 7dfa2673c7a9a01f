"""Use your own mesh as the tool: write it to a file with a JSON sidecar, pass the path.

The sidecar gives what a mesh file cannot: the mass [kg] and the keypoints (``grasp``, where
the fingers close; ``contact``, the part that does the work), in the file's units and axes.
``scale`` converts them to metres; ``up`` says which file axis points up (docs/tools.md).

Run: ``python docs/examples/custom_mesh_tool.py [--steps 50] [--out DIR]``
"""

from __future__ import annotations

import argparse
import json
import pathlib
import tempfile

import gymnasium as gym
import numpy as np
import trimesh

import toolanalogy_envs as te


def write_hook(folder: pathlib.Path) -> pathlib.Path:
    """An L-shaped hook in millimetres: a 600 mm shaft and a 150 mm blade, 25 mm thick."""
    shaft = trimesh.creation.box((600, 25, 25))
    shaft.apply_translation((300, 0, 12.5))
    blade = trimesh.creation.box((25, 150, 25))
    blade.apply_translation((587.5, 62.5, 12.5))
    mesh = trimesh.util.concatenate([shaft, blade])
    path = folder / "my_hook.stl"
    mesh.export(path)
    sidecar = {"mass": 0.4, "scale": 0.001, "up": "z",
               "keypoints": {"grasp": [40, 0, 12.5], "contact": [587.5, 100, 12.5]}}
    path.with_suffix(".json").write_text(json.dumps(sidecar))
    return path


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--steps", type=int, default=50, help="random steps to take")
    parser.add_argument("--out", type=pathlib.Path, default=None,
                        help="folder for the mesh files (default: a temporary one)")
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        folder = args.out or pathlib.Path(tmp)
        folder.mkdir(parents=True, exist_ok=True)
        path = write_hook(folder)
        env = gym.make("ToolPull-v0", tool=str(path))  # or tool=te.Tool.from_file(...)
        obs, info = env.reset(seed=0)
        print(f"holding {info['tool']!r}: {env.unwrapped.tool}")
        rng = np.random.default_rng(0)
        total = 0.0
        for _ in range(args.steps):
            obs, reward, terminated, truncated, info = env.step(rng.uniform(-1, 1, 7))
            total += reward
            if terminated or truncated:
                break
        env.close()
        print(f"{args.steps} random steps: return {total:.2f}, success {info['is_success']}")
        # The same tool with the paper's keypoint skill, judged by the physics:
        result = te.rollout("ToolPull-v0", str(path), seed=0)
        print(f"skill rollout: success={result.success} ({result.reason})")


if __name__ == "__main__":
    main()
