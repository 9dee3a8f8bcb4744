"""omnivo.scale: where many independent tasks run.

``engines`` runs one module-level function over a list of tasks on this machine (a process pool, the
default) or on a Ray cluster (the optional extra ``omnivo[cluster]``), with one interface for both.
``omnivo batch`` (``omnivo.vo.batch``) and ``omnivo synth pairs|sequence`` use it; it decides
nothing about the work itself and imports no other omnivo package but ``errors``.
"""
