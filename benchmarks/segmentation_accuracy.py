"""Part segmentation accuracy on the object library (the paper's SAMPart3D reached about 66%).

Every object with known parts (the three source tools and the library's ``role="library"``
objects) is given to the segmenter as one unlabelled mesh and scored against its parts with
:func:`toolanalogy_reasoner.segmentation.score_segmentation`: correct when the predicted role
classes equal the true ones and every class's surface-sample IoU exceeds 0.5.

Conditions (``--conditions``):

* ``as_built``: the concatenated part meshes, with the grasp keypoint;
* ``no_grasp``: the same without the grasp keypoint;
* ``yawed``: turned by a random yaw and shifted in plan (seeded), with the grasp keypoint;
* ``resampled``: another surface sampling seed for the segmenter;
* ``fused``: faces inside (or on) another part removed, as in a single downloaded mesh: no
  internal seams, so a lid resting on a body of the same outline is invisible.

Example:
    python benchmarks/segmentation_accuracy.py
    python benchmarks/segmentation_accuracy.py --conditions as_built fused --verbose
"""

from __future__ import annotations

import argparse
import os
import pathlib
import sys
import time

os.environ.setdefault("MENAGERIE_ROOT", str(pathlib.Path(__file__).resolve().parents[2]
                                            / "shared" / "menagerie"))

import numpy as np  # noqa: E402
import trimesh  # noqa: E402

from toolanalogy_envs.objects import make_tool  # noqa: E402
from toolanalogy_envs.tool import Tool  # noqa: E402
from toolanalogy_reasoner.segmentation import (  # noqa: E402
    SegmenterConfig,
    ground_truth_classes,
    library_tools,
    role_class,
    score_segmentation,
    segment_mesh,
)

CONDITIONS = ("as_built", "no_grasp", "yawed", "resampled", "fused")
SOURCES = ("hockey_stick", "wooden_spoon", "step_box")
PAPER_SAMPART3D = 0.66


def fused_mesh(tool: Tool) -> trimesh.Trimesh:
    """The tool's mesh without the faces that lie inside or on another part (no seams)."""
    names = list(tool.parts)
    keep_meshes = []
    max_edge = float(max(tool.mesh.extents)) / 50  # remove material locally, not whole faces
    for name in names:
        verts, faces = trimesh.remesh.subdivide_to_size(tool.parts[name].vertices,
                                                        tool.parts[name].faces, max_edge,
                                                        max_iter=10)
        mesh = trimesh.Trimesh(verts, faces, process=False)
        centres = mesh.triangles_center
        drop = np.zeros(len(centres), dtype=bool)
        for other in names:
            if other == name:
                continue
            o = tool.parts[other]
            lo, hi = o.bounds - 1e-6, o.bounds + 1e-6
            near = np.all((centres >= lo[0]) & (centres <= hi[1]), axis=1) & ~drop
            if not near.any():
                continue
            idx = np.flatnonzero(near)
            inside = o.contains(centres[idx]) if o.is_watertight else np.zeros(len(idx), bool)
            _, dist, _ = trimesh.proximity.closest_point(o, centres[idx])
            drop[idx[inside | (dist < 1e-6)]] = True
        if (~drop).any():
            keep_meshes.append(mesh.submesh([np.flatnonzero(~drop)], append=True))
    return trimesh.util.concatenate(keep_meshes)


def run_condition(tool: Tool, condition: str, rng: np.random.Generator):
    points, truth = ground_truth_classes(tool)
    mesh, grasp = tool.mesh, tool.keypoints.get("grasp")
    config = SegmenterConfig()
    if condition == "no_grasp":
        grasp = None
    elif condition == "yawed":
        transform = trimesh.transformations.rotation_matrix(rng.uniform(0, 2 * np.pi), (0, 0, 1))
        transform[:2, 3] = rng.uniform(-0.5, 0.5, 2)
        mesh = mesh.copy()
        mesh.apply_transform(transform)
        points = trimesh.transform_points(points, transform)
        grasp = trimesh.transform_points(np.asarray(grasp)[None], transform)[0]
    elif condition == "resampled":
        config = SegmenterConfig(seed=7)
    elif condition == "fused":
        mesh = fused_mesh(tool)
    start = time.perf_counter()
    seg = segment_mesh(mesh, grasp=grasp, config=config)
    elapsed = time.perf_counter() - start
    predicted = np.array([role_class(str(r)) for r in seg.label_points(points)], dtype=object)
    return score_segmentation(truth, predicted, name=tool.name, kind=seg.kind), elapsed


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter,
                                     epilog=__doc__.split("\n\n", 1)[1])
    parser.add_argument("--conditions", nargs="+", choices=CONDITIONS, default=list(CONDITIONS),
                        help="conditions to run (default: all)")
    parser.add_argument("--task", choices=("pull", "scoop", "reach"), default=None,
                        help="only this task's library objects (default: all)")
    parser.add_argument("--no-sources", action="store_true",
                        help="leave out the three source tools")
    parser.add_argument("--seed", type=int, default=0, help="seed of the yawed condition")
    parser.add_argument("--verbose", action="store_true", help="print every object's IoUs")
    args = parser.parse_args(argv)

    tools = [] if args.no_sources else [make_tool(n) for n in SOURCES]
    tools += library_tools(args.task)
    if not tools:
        print("no objects to score (is the object library registered?)", file=sys.stderr)
        return 1
    rows = {c: [] for c in args.conditions}
    for condition in args.conditions:
        rng = np.random.default_rng(args.seed)
        for tool in tools:
            rows[condition].append(run_condition(tool, condition, rng))

    width = max(len(t.name) for t in tools)
    print(f"{'object':{width}s}  {'true classes':24s}  " + "  ".join(f"{c:>9s}" for c in rows))
    for i, tool in enumerate(tools):
        first = rows[args.conditions[0]][i][0]
        cells = "  ".join(f"{'ok' if rows[c][i][0].correct else 'WRONG':>9s}" for c in rows)
        print(f"{tool.name:{width}s}  {'+'.join(first.true_classes):24s}  {cells}")
        if args.verbose:
            for c in rows:
                score = rows[c][i][0]
                ious = ", ".join(f"{k} {v:.2f}" for k, v in score.iou.items())
                print(f"{'':{width}s}    {c}: {score.kind}, predicted "
                      f"{'+'.join(score.predicted_classes)}; IoU {ious}")
    print()
    print(f"{'condition':12s} {'correct':>9s} {'accuracy':>9s} {'s/object':>9s}")
    for c, results in rows.items():
        n_ok = sum(r[0].correct for r in results)
        mean_t = float(np.mean([r[1] for r in results]))
        print(f"{c:12s} {n_ok:>4d}/{len(results):<4d} {n_ok / len(results):>9.0%} {mean_t:>9.2f}")
    print(f"{'SAMPart3D':12s} {'(paper)':>9s} {PAPER_SAMPART3D:>9.0%}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
