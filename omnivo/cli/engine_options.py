"""``--engine local|ray`` and ``--address``: the options that pick where the tasks of a command run
(``omnivo batch``, ``omnivo synth pairs|sequence``; the engines are ``omnivo.scale.engines``)."""

from __future__ import annotations

from omnivo.scale.engines import ENGINES, make_engine


def add_engine_arguments(p) -> None:
    p.add_argument("--engine", choices=ENGINES, default="local",
                   help="where the tasks run: 'local' (default) a process pool on this machine; 'ray' a Ray "
                        "cluster (pip install 'omnivo[cluster]')")
    p.add_argument("--address",
                   help="with --engine ray: the running Ray cluster to use (HOST:PORT of `ray start --head`, or "
                        "'auto'; default $RAY_ADDRESS); without it a local Ray is started with --workers CPUs")


def engine_from_args(args, *, workers: int | None, cpus_per_task: float):
    """The engine of ``args.engine`` / ``args.address`` (``omnivo.scale.engines.make_engine``)."""
    return make_engine(args.engine, workers=workers, address=args.address, cpus_per_task=cpus_per_task)
