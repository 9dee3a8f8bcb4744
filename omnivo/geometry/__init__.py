"""Pure spherical geometry: ERP, top-bottom stereo, normals, cubemaps, rectification, poses.

No file I/O, no plotting and no import of other omnivo packages.
"""
