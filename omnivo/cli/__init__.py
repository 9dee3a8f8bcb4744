"""omnivo.cli: the ``omnivo`` command line.

Each subcommand is a module ``omnivo.cli.<name>`` with ``register(subparsers)`` (adds its parser
and sets ``func=run``) and ``run(args) -> int``, a thin wrapper over a library function.  Modules
are listed in :data:`omnivo.cli.main.COMMANDS`.  Heavy imports belong inside ``run``.
"""
