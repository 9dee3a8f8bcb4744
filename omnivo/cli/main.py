"""``omnivo`` entry point: argparse with one subcommand per module named in :data:`COMMANDS`."""

from __future__ import annotations

import argparse
import importlib
import os
import sys

from omnivo.errors import OmnivoError

COMMANDS: tuple[str, ...] = (
    "demo", "run", "batch", "eval", "eval_map", "info", "calibrate", "stereo", "eval_stereo", "synth",
    "normals", "eval_normals", "train", "import_", "export",
)
"""Subcommand modules under omnivo.cli, in the order ``omnivo --help`` lists them."""

PASSTHROUGH_COMMANDS = ("batch",)
"""Subcommands that get everything after the first ``--`` as ``args.passthrough`` (``omnivo batch``:
the options of ``omnivo run``); for the others ``--`` keeps argparse's meaning."""

EXIT_ERROR = 2
"""Exit status for an error the user can act on (also argparse's usage error)."""

EXIT_INTERRUPTED = 130
"""Exit status after Ctrl-C (128 + SIGINT)."""


OMP_WAIT_POLICY = ("OMP_WAIT_POLICY", "PASSIVE")
"""Default for OpenMP idle threads in every command (torch-based ones: ``train``, ``normals``,
``--stereo hos``): sleep instead of spinning.  On a small shared CPU (2 cores, a DataLoader worker,
other jobs) spinning threads made a tiny-preset training step 3–6× slower.  A user's value wins."""


def set_thread_defaults() -> None:
    """Apply :data:`OMP_WAIT_POLICY` unless set (only effective before torch starts OpenMP)."""
    if "torch" not in sys.modules:
        os.environ.setdefault(*OMP_WAIT_POLICY)


def set_process_defaults() -> None:
    """What every ``omnivo`` command sets for its process first: :func:`set_thread_defaults` and the
    allocator's limits (:func:`omnivo.allocator.keep_freed_memory`: per-frame maps reuse freed memory
    instead of faulting in fresh pages).  Tools that time a command call this too."""
    from omnivo.allocator import keep_freed_memory

    set_thread_defaults()
    keep_freed_memory()


class VersionAction(argparse.Action):
    """``--version``: omnivo's version, then Python's and the key dependencies' (``omnivo.versions``,
    as ``run.json`` records them), read only when asked for."""

    def __init__(self, option_strings, dest=argparse.SUPPRESS, default=argparse.SUPPRESS, help=None):
        super().__init__(option_strings, dest, nargs=0, default=default, help=help)

    def __call__(self, parser, namespace, values, option_string=None):
        from omnivo.versions import format_versions

        print(format_versions())
        parser.exit()


def build_parser() -> argparse.ArgumentParser:
    """The ``omnivo`` parser with every subcommand of :data:`COMMANDS` registered."""
    parser = argparse.ArgumentParser(
        prog="omnivo", description="Omnidirectional (360°) top-bottom stereo visual odometry."
    )
    parser.add_argument("--version", action=VersionAction,
                        help="print the versions of omnivo, Python and the key dependencies, and exit")
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for name in COMMANDS:
        importlib.import_module(f"omnivo.cli.{name}").register(subparsers)
    return parser


def _error(message: str) -> None:
    print(f"omnivo: error: {' '.join(message.split())}", file=sys.stderr)


def split_passthrough(argv: list[str]) -> tuple[list[str], list[str] | None]:
    """``argv`` → (the part argparse reads, the tokens after the first ``--`` or None), for the
    commands of :data:`PASSTHROUGH_COMMANDS` only."""
    command = next((a for a in argv if not a.startswith("-")), None)
    if command in PASSTHROUGH_COMMANDS and "--" in argv:
        k = argv.index("--")
        return argv[:k], argv[k + 1:]
    return argv, None


def main(argv: list[str] | None = None) -> int:
    """Run ``omnivo`` with ``argv`` (default ``sys.argv[1:]``) → exit status.

    OmnivoError → one line ``omnivo: error: <message>`` on stderr and status 2, no traceback;
    Ctrl-C → ``omnivo: error: interrupted`` and status 130.
    """
    set_process_defaults()
    try:
        parser = build_parser()
        argv, passthrough = split_passthrough(list(sys.argv[1:] if argv is None else argv))
        args = parser.parse_args(argv)
        if passthrough is not None:
            args.passthrough = passthrough
        return int(args.func(args) or 0)
    except SystemExit as e:  # argparse: --help, --version, usage errors
        return e.code if isinstance(e.code, int) else (0 if e.code is None else EXIT_ERROR)
    except OmnivoError as e:
        _error(str(e))
        return EXIT_ERROR
    except KeyboardInterrupt:
        _error("interrupted")
        return EXIT_INTERRUPTED


if __name__ == "__main__":
    sys.exit(main())
