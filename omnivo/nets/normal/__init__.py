"""Omnidirectional heading-aligned normal estimator (the stereo network's monocular prior).

Components, each with its own config: :mod:`.stem` (convolutional patch embedding), :mod:`.vit`
(backbone), :mod:`.ray_embedding`, :mod:`.cross_attention`, :mod:`.decoder`, :mod:`.head`; assembled
in :mod:`.model`, sized by the presets of :mod:`.config`.  :mod:`.loss` is the training loss, :mod:`.checkpoint` saves and loads
weights with their config, :mod:`.inference` runs a trained model on ERP images.
"""

from .config import NormalNetConfig, PRESETS, normal_config
from .model import NormalEstimator, NormalOutput, to_camera_frame, to_heading_aligned
from .ray_embedding import lonlat_map

__all__ = ["NormalNetConfig", "PRESETS", "normal_config", "NormalEstimator", "NormalOutput",
           "to_camera_frame", "to_heading_aligned", "lonlat_map"]
