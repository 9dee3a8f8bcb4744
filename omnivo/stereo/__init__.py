"""omnivo.stereo: top-bottom ERP stereo backends behind one interface.

``matcher = omnivo.stereo.load("sgbm", **config)``; ``matcher(top, bottom, calib) -> StereoResult``.
"""

from .base import (StereoMatcher, StereoResult, RigGeometry, available, backend_class, check_pair, load, register,
                   stereo_for_frame)

__all__ = ["StereoMatcher", "StereoResult", "RigGeometry", "available", "backend_class", "check_pair",
           "load", "register", "stereo_for_frame"]
