"""omnivo.stereo: top-bottom ERP stereo backends behind one interface.

``matcher = omnivo.stereo.load("sgbm", **config)``; ``matcher(top, bottom, calib) -> StereoResult`` for an
ideal pair; ``match_rig(matcher, top, bottom, rig)`` / ``frame_stereo(matcher, frame, rig)`` for a real rig.
"""

from .base import StereoMatcher, StereoResult, RigGeometry, available, backend_class, check_pair, load, register
from .rig_stereo import frame_stereo, match_rig

__all__ = ["StereoMatcher", "StereoResult", "RigGeometry", "available", "backend_class", "check_pair",
           "frame_stereo", "load", "match_rig", "register"]
