"""Learned networks: the heading-aligned normal prior (:mod:`omnivo.nets.normal`) and the
shared config helpers (:mod:`omnivo.config`).  Bundled weights live in ``omnivo/nets/weights``.

Importing a subpackage imports torch; this package itself does not.
"""
