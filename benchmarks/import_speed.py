"""Import speed: a dense, open, noisy scan -> Tool.from_file -> collision hulls, cold and warm.

The script makes its own scans (seeded): the hockey stick's shaft and blade fused into one
surface, refined to about --faces faces (and --small-faces for the small case), moved by 1 mm
Gaussian noise along the vertex normals, with a few holes cut 3 cm or more from the keypoints.
Each is written as binary PLY and as OBJ. For every file it times, in the same run:

  * new: Tool.from_file (load and checks), the decimation to the face budget, CoACD, the total
    cold time (empty hull cache) and its CPU time (CoACD's threads added up), and the warm time
    (hulls cached): a new Tool.from_file plus collision_shapes(), and the cache hit alone
    (collision_shapes() of a new Tool of the loaded mesh), wall and CPU;
  * old: the pipeline before the face budget (trimesh.load with process=True, the keypoint
    check through trimesh's r-tree, CoACD on the full mesh with CoACD's default tree search),
    and the old/new ratio. The machine is shared and noisy: read the ratios, and the CPU times
    next to the wall times.

It then prints how closely each set of hulls covers the full mesh (mm) and, with --rollouts N,
the outcomes of ToolPull-v0 on seeds 0..N-1 for the source tool, the scan with hulls of its
full mesh (old) and the scan with hulls of its decimated mesh (new).

Targets: a 250k-face open scan <= 2 s cold and <= 20 ms from the hull cache.

Usage:
    python benchmarks/import_speed.py [--faces 250000] [--small-faces 10000] [--rollouts 10]
        [--repeats 2] [--out DIR]
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import datetime
import os
import pathlib
import platform
import statistics
import tempfile
import time

import numpy as np
import trimesh

_NOISE = 0.001  # [m] standard deviation of the scan noise along the vertex normals
_HOLES = 5  # holes cut into each scan
_HOLE_RADIUS = 0.004  # [m]
_KEEP_RADIUS = 0.03  # [m] holes stay this far from the keypoints


# ------------------------------------------------------------------------------ the scans
def fused_stick() -> tuple[trimesh.Trimesh, dict[str, np.ndarray]]:
    """The source hockey stick as one closed surface [m] (shaft and blade fused), keypoints."""
    import toolanalogy_envs as te

    source = te.make_tool("hockey_stick")
    mesh = trimesh.boolean.union(list(source.parts.values()), engine="manifold")
    return mesh, dict(source.keypoints)


def make_scan(
    mesh: trimesh.Trimesh, faces: int, rng: np.random.Generator, keep: np.ndarray
) -> trimesh.Trimesh:
    """What a scanner gives of ``mesh`` [m]: about ``faces`` even triangles, noise, holes.

    Args:
        mesh: A closed surface [m].
        faces: Face count to aim for.
        rng: Source of the noise and of the hole centres.
        keep: Points (k, 3) [m] the holes stay away from (the keypoints).
    """
    import manifold3d

    solid = manifold3d.Manifold(
        manifold3d.Mesh(
            np.asarray(mesh.vertices, dtype=np.float32), np.asarray(mesh.faces, dtype=np.uint32)
        )
    )
    edge = np.sqrt(4.0 * mesh.area / (np.sqrt(3.0) * faces))  # equilateral faces of that count
    for _ in range(3):  # long input triangles refine unevenly: correct the edge length twice
        out = solid.refine_to_length(edge).to_mesh()
        edge *= np.sqrt(len(out.tri_verts) / faces)
    dense = trimesh.Trimesh(
        np.asarray(out.vert_properties[:, :3], dtype=np.float64), out.tri_verts, process=False
    )
    dense.merge_vertices()
    vertices = dense.vertices + rng.normal(0.0, _NOISE, (len(dense.vertices), 1)) * (
        dense.vertex_normals
    )
    centres = vertices[dense.faces].mean(axis=1)
    far = np.min(np.linalg.norm(centres[:, None] - keep[None], axis=2), axis=1)
    candidates = centres[far > _KEEP_RADIUS + _HOLE_RADIUS]
    kept = np.ones(len(centres), dtype=bool)
    for centre in candidates[rng.choice(len(candidates), _HOLES, replace=False)]:
        kept &= np.linalg.norm(centres - centre, axis=1) > _HOLE_RADIUS
    scan = trimesh.Trimesh(vertices, dense.faces[kept], process=False)
    scan.remove_unreferenced_vertices()
    return scan


# ------------------------------------------------------------------------------ pipelines
@contextlib.contextmanager
def _hull_cache(path: pathlib.Path):
    old = os.environ.get("TOOLANALOGY_CACHE_DIR")
    os.environ["TOOLANALOGY_CACHE_DIR"] = str(path)
    try:
        yield
    finally:
        if old is None:
            os.environ.pop("TOOLANALOGY_CACHE_DIR", None)
        else:
            os.environ["TOOLANALOGY_CACHE_DIR"] = old


class _Timer:
    """Wall and CPU seconds of every call to some functions (patched in place)."""

    def __init__(self, module, names):
        self.module, self.names, self.wall, self.cpu, self._saved = module, names, {}, {}, {}

    def __enter__(self):
        for name in self.names:
            original = getattr(self.module, name)
            self._saved[name] = original

            def timed(*args, _f=original, _n=name, **kwargs):
                t0, c0 = time.perf_counter(), time.process_time()
                try:
                    return _f(*args, **kwargs)
                finally:
                    self.wall[_n] = self.wall.get(_n, 0.0) + time.perf_counter() - t0
                    self.cpu[_n] = self.cpu.get(_n, 0.0) + time.process_time() - c0

            setattr(self.module, name, timed)
        return self

    def __exit__(self, *exc):
        for name, original in self._saved.items():
            setattr(self.module, name, original)


@dataclasses.dataclass
class Timing:
    """One cold import [s] (wall and CPU) and its warm times [s]."""

    load: float
    decimate: float
    coacd: float
    cold: float
    cold_cpu: float
    warm: float = float("nan")
    warm_hulls: float = float("nan")
    warm_hulls_cpu: float = float("nan")
    hulls: int = 0


OLD_SETTINGS = None  # set in main(): no face budget, CoACD's default tree search


def _new_cold(path, keypoints, cache) -> tuple[Timing, object]:
    from toolanalogy_envs import collision
    from toolanalogy_envs.tool import Tool

    with _hull_cache(cache), _Timer(collision, ["collision_input", "_run_coacd"]) as timer:
        t0, c0 = time.perf_counter(), time.process_time()
        tool = Tool.from_file(path, mass=0.33, keypoints=keypoints)
        load = time.perf_counter() - t0
        shapes = tool.collision_shapes()
        cold, cold_cpu = time.perf_counter() - t0, time.process_time() - c0
    timing = Timing(
        load,
        timer.wall.get("collision_input", 0.0),
        timer.wall.get("_run_coacd", 0.0),
        cold,
        cold_cpu,
        hulls=len(shapes),
    )
    return timing, tool


def _new_warm(path, keypoints, cache, repeats: int) -> tuple[float, float, float]:
    from toolanalogy_envs import collision
    from toolanalogy_envs.tool import Tool

    def fail(*_a, **_k):
        raise AssertionError("the warm path decomposed again")

    whole, hulls, cpu = [], [], []
    with _hull_cache(cache):
        saved = collision._run_coacd, collision.collision_input
        collision._run_coacd = collision.collision_input = fail
        try:
            for _ in range(repeats):
                t0 = time.perf_counter()
                tool = Tool.from_file(path, mass=0.33, keypoints=keypoints)
                tool.collision_shapes()
                whole.append(time.perf_counter() - t0)
                fresh = tool.with_name("again")  # a new Tool object: its hulls come from disk
                t0, c0 = time.perf_counter(), time.process_time()
                fresh.collision_shapes()
                hulls.append(time.perf_counter() - t0)
                cpu.append(time.process_time() - c0)
        finally:
            collision._run_coacd, collision.collision_input = saved
    return statistics.median(whole), statistics.median(hulls), statistics.median(cpu)


def _old_cold(path, keypoints, cache) -> tuple[Timing, list[np.ndarray]]:
    """The import before the face budget: processed load, r-tree check, full-mesh CoACD."""
    from toolanalogy_envs import collision

    with _hull_cache(cache):
        t0, c0 = time.perf_counter(), time.process_time()
        mesh = trimesh.load(path, force="mesh", process=True)
        points = np.array(list(keypoints.values()))
        trimesh.proximity.closest_point(mesh, points)
        if mesh.is_watertight:
            mesh.contains(points)
        load = time.perf_counter() - t0
        t1 = time.perf_counter()
        hulls = collision.convex_hulls(mesh, OLD_SETTINGS)
        coacd = time.perf_counter() - t1
        cold, cold_cpu = time.perf_counter() - t0, time.process_time() - c0
    return Timing(load, 0.0, coacd, cold, cold_cpu, hulls=len(hulls)), hulls


def _old_warm(path, keypoints, cache, repeats: int) -> tuple[float, float, float]:
    from toolanalogy_envs import collision

    whole, hulls, cpu = [], [], []
    with _hull_cache(cache):
        for _ in range(repeats):
            t0 = time.perf_counter()
            mesh = trimesh.load(path, force="mesh", process=True)
            trimesh.proximity.closest_point(mesh, np.array(list(keypoints.values())))
            t1, c1 = time.perf_counter(), time.process_time()
            collision.convex_hulls(mesh, OLD_SETTINGS)
            whole.append(time.perf_counter() - t0)
            hulls.append(time.perf_counter() - t1)
            cpu.append(time.process_time() - c1)
    return statistics.median(whole), statistics.median(hulls), statistics.median(cpu)


# ------------------------------------------------------------------------------ fidelity
def hull_fidelity(
    mesh: trimesh.Trimesh, hulls: list[np.ndarray], volume: float, n: int = 20000
) -> dict[str, float]:
    """How the union of hulls covers a mesh: distances [mm] both ways, volume ratio.

    ``miss``: how far sampled mesh points lie outside every hull; ``bloat``: how far sampled
    points of the union's surface lie from the mesh; ``volume``: union volume over ``volume``.
    """
    solids = [trimesh.convex.convex_hull(h) for h in hulls]
    union = trimesh.boolean.union(solids, engine="manifold") if len(solids) > 1 else solids[0]
    points, _ = trimesh.sample.sample_surface(mesh, n, seed=1)
    miss = np.maximum(-trimesh.proximity.signed_distance(union, points), 0.0)
    outer, _ = trimesh.sample.sample_surface(union, n, seed=2)
    _, bloat, _ = trimesh.proximity.closest_point(mesh, outer)
    return {
        "miss p95": 1e3 * float(np.percentile(miss, 95)),
        "miss max": 1e3 * float(miss.max()),
        "bloat mean": 1e3 * float(bloat.mean()),
        "bloat p95": 1e3 * float(np.percentile(bloat, 95)),
        "bloat max": 1e3 * float(bloat.max()),
        "volume": float(union.volume) / volume,
    }


# ------------------------------------------------------------------------------ main
def _machine() -> str:
    cpu = platform.processor() or platform.machine()
    with contextlib.suppress(OSError):
        for line in pathlib.Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    return f"{cpu}, {os.cpu_count()} CPUs"


def _load() -> str:
    return " ".join(f"{x:.2f}" for x in os.getloadavg())


def main(argv: list[str] | None = None) -> None:
    global OLD_SETTINGS
    parser = argparse.ArgumentParser(
        description=__doc__.split("\n\n")[0],
        epilog=__doc__.split("\n\n", 1)[1],
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--faces", type=int, default=250_000, help="faces of the large scan")
    parser.add_argument("--small-faces", type=int, default=10_000, help="faces of the small scan")
    parser.add_argument("--repeats", type=int, default=2, help="cold imports per pipeline")
    parser.add_argument("--warm-repeats", type=int, default=5, help="warm imports timed")
    parser.add_argument("--rollouts", type=int, default=10, help="ToolPull-v0 seeds per tool")
    parser.add_argument("--formats", default="ply,obj", help="file formats to write and time")
    parser.add_argument("--seed", type=int, default=0, help="seed of the scans' noise and holes")
    parser.add_argument("--out", help="folder for the scan files (default: a temporary one)")
    args = parser.parse_args(argv)

    from toolanalogy_envs import collision

    OLD_SETTINGS = dataclasses.replace(
        collision.DecompositionSettings(), max_faces=0, mcts_iterations=150, mcts_nodes=20
    )
    print(f"date {datetime.date.today()}, machine {_machine()}, load average {_load()}")
    print(f"new settings: {collision.DecompositionSettings()}")
    print(f"old settings: {OLD_SETTINGS}\n")
    rng = np.random.default_rng(args.seed)
    source, keypoints = fused_stick()
    keep = np.array(list(keypoints.values()))
    with tempfile.TemporaryDirectory() as tmp:
        out = pathlib.Path(args.out or tmp)
        out.mkdir(parents=True, exist_ok=True)
        files = []
        for faces in (args.faces, args.small_faces):
            scan = make_scan(source, faces, rng, keep)
            for fmt in [f for f in args.formats.split(",") if f]:
                path = out / f"stick_scan_{faces // 1000}k.{fmt}"
                scan.export(path)
                files.append((path, scan))
        header = (
            f"{'file':22s} {'faces':>7s} {'pipeline':8s} {'load [s]':>9s} {'decim. [s]':>10s} "
            f"{'CoACD [s]':>9s} {'cold [s]':>9s} {'cold CPU [s]':>12s} {'warm [ms]':>9s} "
            f"{'hit [ms]':>8s} {'hit CPU [ms]':>12s} {'hulls':>5s}"
        )
        print(header)
        results = {}
        for path, scan in files:
            rows = {"new": [], "old": []}
            hulls = {}
            for _ in range(args.repeats):  # alternate, so both see the same noise
                for name in ("new", "old"):
                    with tempfile.TemporaryDirectory() as cache:
                        if name == "new":
                            timing, tool = _new_cold(path, keypoints, pathlib.Path(cache))
                            timing.warm, timing.warm_hulls, timing.warm_hulls_cpu = _new_warm(
                                path, keypoints, pathlib.Path(cache), args.warm_repeats
                            )
                            hulls["new"] = [s.vertices for s in tool.collision_shapes()]
                        else:
                            timing, hulls["old"] = _old_cold(path, keypoints, pathlib.Path(cache))
                            timing.warm, timing.warm_hulls, timing.warm_hulls_cpu = _old_warm(
                                path, keypoints, pathlib.Path(cache), args.warm_repeats
                            )
                    rows[name].append(timing)
            best = {k: min(v, key=lambda t: t.cold) for k, v in rows.items()}
            for name, t in best.items():
                print(
                    f"{path.name:22s} {len(scan.faces):7d} {name:8s} {t.load:9.3f} "
                    f"{t.decimate:10.3f} {t.coacd:9.3f} {t.cold:9.3f} {t.cold_cpu:12.3f} "
                    f"{t.warm * 1e3:9.1f} {t.warm_hulls * 1e3:8.1f} {t.warm_hulls_cpu * 1e3:12.1f} "
                    f"{t.hulls:5d}"
                )
            o, n = best["old"], best["new"]
            print(
                f"{'':22s} {'':7s} {'old/new':8s} {o.load / n.load:8.1f}x {'':10s} "
                f"{o.coacd / n.coacd:8.1f}x {o.cold / n.cold:8.1f}x "
                f"{o.cold_cpu / n.cold_cpu:11.1f}x {o.warm / n.warm:8.1f}x "
                f"{o.warm_hulls / n.warm_hulls:7.1f}x {o.warm_hulls_cpu / n.warm_hulls_cpu:11.1f}x",
                flush=True,
            )
            results[path] = (scan, hulls)
        print(f"\nload average {_load()}\n")

        volume = float(source.volume)
        print("hull fidelity against the full scan (mm; volume: hull union / source solid)")
        for path, (scan, hulls) in results.items():
            if path.suffix != files[0][0].suffix:
                continue  # the same scan in another format has the same hulls
            for name, h in hulls.items():
                f = hull_fidelity(scan, h, volume)
                print(
                    f"  {path.stem:18s} {name}: "
                    + ", ".join(f"{k} {v:.2f}" for k, v in f.items())
                    + f", {len(h)} hulls"
                )

        if args.rollouts > 0:
            _compare_rollouts(files[0][0], keypoints, results[files[0][0]][1], args.rollouts)
    print(f"\nload average {_load()}")


def _compare_rollouts(path, keypoints, hulls, seeds: int) -> None:
    import toolanalogy_envs as te
    from toolanalogy_envs.assembly import CollisionShape
    from toolanalogy_envs.tool import Tool

    def with_hulls(tool: Tool, vertices: list[np.ndarray]) -> Tool:
        shapes = tuple(
            CollisionShape("mesh", (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0), v)
            for v in vertices
        )
        return dataclasses.replace(tool, primitives=shapes)

    scan = Tool.from_file(path, mass=0.33, keypoints=keypoints, name="scan")
    tools = {
        "source hockey_stick": te.make_tool("hockey_stick"),
        "scan, full-mesh hulls": with_hulls(scan, hulls["old"]),
        "scan, decimated hulls": with_hulls(scan, hulls["new"]),
    }
    print(f"\nToolPull-v0 outcomes, seeds 0-{seeds - 1} (1 = success)")
    outcomes = {}
    for label, tool in tools.items():
        t0 = time.perf_counter()
        outcomes[label] = [te.rollout("ToolPull-v0", tool, seed=s).success for s in range(seeds)]
        wins = "".join("1" if x else "0" for x in outcomes[label])
        print(
            f"  {label:24s} {wins}  {sum(outcomes[label])}/{seeds}  "
            f"({(time.perf_counter() - t0) / seeds:.2f} s per rollout)",
            flush=True,
        )
    same = len({tuple(v) for v in outcomes.values()}) == 1
    print(f"  identical outcomes: {same}")


if __name__ == "__main__":
    main()
