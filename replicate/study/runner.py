"""Run the study's parts unit by unit, resumable, with one progress bar."""
from __future__ import annotations

import json
from pathlib import Path

from replicate.study import camera, effects, integrators, protocol, scale
from replicate.study.config import StudyConfig
from replicate.study.store import PartStore, stamp, unit_key, write_text_atomic

__all__ = ["PARTS", "run_study", "part_frames"]

#: part name -> (config prefix, units(cfg), run(cfg, **unit) -> rows)
PARTS = {
    "p1_restitution": ("restitution", integrators.restitution_units, integrators.run_restitution),
    "p1_energy": ("energy", integrators.energy_units, integrators.run_energy),
    "p1_cost": ("cost", integrators.cost_units, integrators.run_cost),
    "p1_obs": ("obs", integrators.obs_units, integrators.run_obs),
    "p2_cost": ("effect", effects.effect_cost_units, effects.run_effect_cost),
    "p2_obs": ("effect", effects.effect_obs_units, effects.run_effect_obs),
    "p3_scale": ("scale", scale.scale_units, scale.run_scale),
    "p3_peers": ("scale", scale.peer_units, scale.run_peer),
    "p4_camera": ("camera", camera.camera_units, camera.run_camera),
    "p4_e2e": ("e2e", camera.e2e_units, camera.run_e2e),
    "p5_sweeps": ("protocol", protocol.protocol_units, None),
}


#: Parts that run no simulation: keyed on the camera's code alone.
CAMERA_ONLY = {"p4_camera": ("vision",)}


def _planned(cfg: StudyConfig, parts):
    plan = {}
    for name in parts:
        prefix, units, _ = PARTS[name]
        packages = CAMERA_ONLY.get(name)
        plan[name] = [(u, unit_key(name, u, cfg.part(prefix), packages)) for u in units(cfg)]
    return plan


def part_frames(cfg: StudyConfig, out: Path, parts=tuple(PARTS)) -> dict:
    """{part: DataFrame} of the finished units of this configuration (the current keys only)."""
    plan = _planned(cfg, parts)
    return {name: PartStore(out, name).rows({k for _, k in plan[name]}) for name in parts}


def run_study(cfg: StudyConfig, out, parts=tuple(PARTS), progress: bool = True) -> dict:
    """Compute what is missing of ``parts`` into ``out``; return {part: DataFrame}.

    Each unit's rows are written to ``out/<part>.csv`` (atomically) as soon
    as the unit ends, so a killed study resumes where it stopped.
    """
    from tqdm.auto import tqdm

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    unknown = set(parts) - set(PARTS)
    if unknown:
        raise ValueError(f"parts {sorted(unknown)} are not allowed: one of {list(PARTS)}")
    plan = _planned(cfg, parts)
    stores = {name: PartStore(out, name) for name in parts}
    total = sum(len(v) for v in plan.values())
    done = sum(stores[n].has(k) for n, v in plan.items() for _, k in v)
    bar = tqdm(total=total, initial=done, desc="bench study", unit="unit", disable=not progress,
               dynamic_ncols=True)
    try:
        for name, units in plan.items():
            run = PARTS[name][2]
            for unit, key in units:
                if stores[name].has(key):
                    continue
                bar.set_postfix_str(f"{name} {' '.join(f'{k}={v}' for k, v in unit.items())}",
                                    refresh=True)
                if name == "p5_sweeps":
                    rows = protocol.run_protocol(cfg, **unit, out=out)
                else:
                    rows = run(cfg, **unit)
                stores[name].add(key, rows)
                bar.update(1)
    finally:
        bar.close()
    meta = stamp() | {"config": json.loads(cfg.to_json())}
    write_text_atomic(out / "meta.json", json.dumps(meta, indent=2))
    return {name: stores[name].rows({k for _, k in plan[name]}) for name in parts}
