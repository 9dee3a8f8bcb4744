"""omnivo.io: file formats (calib.yaml, ERP images, trajectories, sequence folders).

Imports only :mod:`omnivo.geometry` and :mod:`omnivo.errors`.
"""

from omnivo.io.calib import Calib, load_calib, save_calib
from omnivo.io.images import image_size, read_rgb, write_rgb
from omnivo.io.info import SequenceInfo, sequence_info
from omnivo.io.sequence import Frame, Sequence, SequenceWriter, open_sequence
from omnivo.io.trajectory import read_kitti, read_tum, write_kitti, write_tum

__all__ = [
    "Calib", "load_calib", "save_calib",
    "image_size", "read_rgb", "write_rgb",
    "SequenceInfo", "sequence_info",
    "Frame", "Sequence", "SequenceWriter", "open_sequence",
    "read_kitti", "read_tum", "write_kitti", "write_tum",
]
