"""What a sweep runs and what each result is called: the spec, the plan, the keys.

Every point (N, seed) has a **key**: the SHA-256 of its scene's digest, the
pipeline options, the protocol, the result format, the code that computes it
(:func:`code_digest`) and (chain protocol) the key of the point it starts
from. A changed parameter is a different key, hence a different file; nothing
stale is ever reused.
"""
from __future__ import annotations

import functools
import hashlib
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from replicate.pipeline import PipelineOptions

__all__ = ["RESULT_FORMAT", "SweepSpec", "Point", "plan", "code_digest", "point_key",
           "estimate_cost"]

#: Bump when the content of a result file changes meaning.
RESULT_FORMAT = "replicate-result-2"

# µs per Gear6 step measured on one core (N: µs); Verlet is cheaper. For ETA and ordering.
_US_PER_STEP = {1: 0.13, 10: 0.7, 40: 3.8, 78: 9.0}


def estimate_cost(n: int, scene) -> float:
    """Rough core-seconds of one point: simulation plus render+track (≈ 500 frames/s)."""
    xs, ys = zip(*sorted(_US_PER_STEP.items()))
    us = float(np.interp(n, xs, ys)) * (0.65 if scene.run.integrator == "verlet" else 1.0)
    steps = (scene.run.relax + scene.run.record) / scene.run.dt
    return us * 1e-6 * steps + scene.run.record_samples / 500.0


@dataclass(frozen=True)
class SweepSpec:
    """What to run: the base scene, the N and seeds, the pipeline, the protocol."""

    base_toml: str
    ns: tuple
    seeds: tuple
    options: PipelineOptions = PipelineOptions()
    protocol: str = "independent"

    def __post_init__(self):
        if self.protocol not in ("independent", "chain"):
            raise ValueError(f"protocol = {self.protocol!r}: allowed 'independent', 'chain'")
        if not self.ns:
            raise ValueError("ns is empty: give at least one N")
        if any((not isinstance(n, int)) or n < 1 for n in self.ns):
            raise ValueError(f"ns = {self.ns!r}: every N must be an integer >= 1")
        if not self.seeds:
            raise ValueError("seeds is empty: give at least one seed")

    def base(self):
        from sim import Scene

        return Scene.from_toml(self.base_toml)


@dataclass(frozen=True)
class Point:
    """One (N, seed) of the plan."""

    n: int
    seed: int
    scene_toml: str
    scene_digest: str
    key: str
    protocol: str
    parent_key: str = ""

    @property
    def name(self) -> str:
        return f"N{self.n:03d}-s{self.seed}-{self.key[:16]}"

    def path(self, out: Path) -> Path:
        return Path(out) / "results" / f"{self.name}.npz"

    def error_path(self, out: Path) -> Path:
        return Path(out) / "results" / f"{self.name}.error.json"

    def scene(self):
        from sim import Scene

        return Scene.from_toml(self.scene_toml)


@functools.lru_cache(maxsize=1)
def code_digest() -> str:
    """SHA-256 of the code that makes a result (sim, vision, analysis, pipeline, worker).

    Part of every key: after an edit of the simulator, the camera, the
    tracker, the analysis or the worker, old results are not reused.
    """
    root = Path(__file__).resolve().parents[2]
    files = sorted(f for pkg in ("sim", "vision", "analysis") for f in (root / pkg).rglob("*.py"))
    files += [root / "replicate" / "pipeline.py", root / "replicate" / "sweep" / "worker.py",
              root / "replicate" / "sweep" / "restitution.py"]
    h = hashlib.sha256()
    for f in files:
        h.update(str(f.relative_to(root)).encode())
        h.update(f.read_bytes())
    return h.hexdigest()


def point_key(scene_digest: str, options: PipelineOptions, protocol: str, parent: str) -> str:
    """The key of one point (see the module's docstring)."""
    text = json.dumps({"format": RESULT_FORMAT, "code": code_digest(), "scene": scene_digest,
                       "pipeline": json.loads(options.to_json()), "protocol": protocol,
                       "parent": parent}, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()


def plan(spec: SweepSpec) -> list[list[Point]]:
    """The points, grouped in tasks: one point per task (independent) or one chain per seed.

    Every point's scene is built and validated here, so a bad request fails
    before anything is written.
    """
    base = spec.base()
    tasks: list[list[Point]] = []
    ns = sorted(set(spec.ns))
    for seed in spec.seeds:
        parent = ""
        chain: list[Point] = []
        for i, n in enumerate(ns):
            initial = "given" if (spec.protocol == "chain" and i > 0) else "packing"
            scene = base.replace(**{"run.n": int(n), "run.seed": int(seed), "run.initial": initial})
            digest = scene.digest()
            key = point_key(digest, spec.options, spec.protocol,
                            parent if spec.protocol == "chain" else "")
            p = Point(int(n), int(seed), scene.to_toml(), digest, key, spec.protocol, parent)
            if spec.protocol == "chain":
                chain.append(p)
                parent = key
            else:
                tasks.append([p])
        if chain:
            tasks.append(chain)
    if spec.protocol == "independent":  # dearest first: better load balance
        tasks.sort(key=lambda t: -estimate_cost(t[0].n, base))
    return tasks
