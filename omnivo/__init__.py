"""omnivo: omnidirectional (360°) top-bottom stereo visual odometry.

Layers (arrows point down): ``cli`` → ``vo``/``mapping``/``eval``/``viz``/``train`` →
``stereo``/``synth``/``nets`` → ``io`` → ``geometry``.  ``geometry`` is pure maths and
imports no other omnivo package.
"""

__version__ = "0.1.0"
