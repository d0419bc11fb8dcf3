"""Tracer detectors (compatibility module): they live in ``vision.detectors``.

``from vision.detect import DETECTORS, detect_paper, ...`` keeps working;
each detector is its own module under ``vision/detectors/``.
"""

from .detectors import *  # noqa: F401,F403
from .detectors import __all__  # noqa: F401
