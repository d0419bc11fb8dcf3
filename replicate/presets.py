"""Named scene presets for ``replicate run`` and ``replicate simulate`` (``--preset NAME``).

A preset is a small dict of scene overrides (``"section.key": value``), applied
to the base scene before any explicit flag, so ``--dt`` or ``--integrator``
still win. None is the default: without ``--preset`` a run uses the paper's
settings (Gear6, dt = 5e-5 s).

``fast``: the cheapest setting that ``replicate bench study`` (docs/STUDY.md,
part 1) found to reproduce f_cc and E_kin of a resolved reference within 2.64
combined standard errors (5 %, Bonferroni over its 6 tests; 8 seeds each) at
N = 10, 45, 70: Verlet, impulse friction, the largest time step the scene
accepts that divides the 20 ms sampling interval (0.02 s / 255 = 78.4 µs;
the scene's limit is the contact at 1 m/s in 20 steps, 78.5 µs). Measured on
the kernel of this stop (docs/STUDY.md): 1.6 times cheaper than the paper's
Gear6 at 5e-5 s at N = 70 (0.032 against 0.051 s per simulated second); its
restitution coefficient differs from a DOP853 integration of the contact law
by 1.0e-3 at 1 m/s and 3e-5 at 0.1 m/s. The study's comparison resolves
about 4 statistical errors of one 100 s run, not one: a preset for surveys
and quick looks, not for final numbers.
"""
from __future__ import annotations

PRESETS: dict[str, dict] = {
    "fast": {"run.integrator": "verlet", "contact.shear_treatment": "impulse",
             "run.dt": 0.02 / 255},
}


def apply_preset(scene, name: str | None):
    """``scene`` with the preset's overrides (unchanged for None); error names the allowed ones."""
    if name is None:
        return scene
    if name not in PRESETS:
        raise ValueError(f"--preset = {name!r}: must be one of {', '.join(sorted(PRESETS))}")
    return scene.replace(**PRESETS[name])
