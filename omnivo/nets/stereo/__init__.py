"""H-OmniStereo matching network (the ``hos`` stereo backend's model), over the frozen normal prior.

Components, each with its own config: :mod:`.features` (side CNN, context net), :mod:`.adapter`
(side-tuning adapter), :mod:`.cost_volume`, :mod:`.cost_filter`, :mod:`.corr_lookup`,
:mod:`.update` (disparity and uncertainty ConvGRUs), :mod:`.upsample`; longitude wrap-around in
:mod:`.wrap`; assembled in :mod:`.model`, sized by the presets of :mod:`.config`; :mod:`.loss` holds
the stage-2/3 losses and :mod:`.inference` loads checkpoints and runs the model on ERP images.
"""

from .config import PRESETS, HOmniStereoConfig, stereo_config
from .model import HOmniStereo, HOmniStereoOutput

__all__ = ["PRESETS", "HOmniStereoConfig", "stereo_config", "HOmniStereo", "HOmniStereoOutput"]
