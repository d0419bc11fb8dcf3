"""What accuracy costs in time: one study of the simulator and the camera (issue 14).

``replicate bench study`` runs it; :func:`run_study` computes the five parts
unit by unit into an output folder (one CSV per part, resumable);
:func:`summarise` turns them into tables (DataFrames) and the answer;
:func:`write_outputs` writes the figures (PNG, stamped with machine, commit
and date) and ``STUDY.md``; :func:`study_section_html` renders the report's
section from a study folder.

Parts (modules): :mod:`.integrators` (1: integrator × dt × friction),
:mod:`.effects` (2), :mod:`.scale` (3), :mod:`.camera` (4), :mod:`.protocol`
(5); :mod:`.reference` holds the independent DOP853 and energy references.
"""
from replicate.study.config import CONFIGS, DEFAULT, QUICK, TINY, StudyConfig
from replicate.study.runner import PARTS, part_frames, run_study

__all__ = ["StudyConfig", "CONFIGS", "DEFAULT", "QUICK", "TINY", "PARTS", "run_study",
           "part_frames", "summarise", "write_outputs", "study_section_html", "find_study"]


def __getattr__(name):
    if name == "summarise":
        from replicate.study.summary import summarise

        return summarise
    if name in ("write_outputs", "study_section_html", "find_study"):
        from replicate.study import render

        return getattr(render, name)
    raise AttributeError(f"module 'replicate.study' has no attribute {name!r}")
