"""Rig self-calibration from a sequence's own images (``omnivo calibrate``): top-bottom matches
(``matches``), the estimate over many frames and writing it into calib.yaml (``sequence``).
The maths over matched rays is ``omnivo.geometry.rig_calibration``."""
