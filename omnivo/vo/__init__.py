"""omnivo.vo: the visual odometry (cubemap flow matching, 3D alignment, pose graph, tracker).

``Odometry(config, stereo, calib)`` tracks frames one at a time; ``omnivo.vo.run.run_sequence``
runs it on a sequence folder and writes the outputs of ``omnivo run``.  The ``gt`` (ground-truth
depth) stereo backend is :mod:`omnivo.stereo.gt_depth`.
"""
