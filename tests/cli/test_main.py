import importlib
import subprocess
import sys
from importlib import metadata

import pytest

from omnivo import __version__
from omnivo.cli import main as cli_main
from omnivo.errors import SequenceError
from omnivo.versions import KEY_PACKAGES, format_versions


@pytest.mark.parametrize("name", cli_main.COMMANDS)
def test_command_modules_register(name):
    assert callable(importlib.import_module(f"omnivo.cli.{name}").register)


def test_parser_builds_with_every_command():
    parser = cli_main.build_parser()
    (subparsers,) = [a for a in parser._actions if a.dest == "command"]
    assert len(subparsers.choices) >= len(cli_main.COMMANDS)


def test_version(capsys):
    assert cli_main.main(["--version"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0] == f"omnivo {__version__}"
    assert lines == format_versions().splitlines()  # what run.json records, one name a line
    names = [line.split(" ", 1)[0] for line in lines]
    assert names == ["omnivo", "python", *KEY_PACKAGES]
    assert lines[names.index("numpy")] == f"numpy {metadata.version('numpy')}"


def test_usage_error_returns_2(capsys):
    assert cli_main.main([]) == 2
    assert "usage: omnivo" in capsys.readouterr().err


def _failing(message_or_exc):
    def run(args):
        raise message_or_exc

    return run


def test_omnivo_error_multiline_message_becomes_one_line(monkeypatch, capsys):
    monkeypatch.setattr("omnivo.cli.info.run", _failing(SequenceError("first\nsecond")))
    assert cli_main.main(["info", "x"]) == 2
    assert capsys.readouterr().err == "omnivo: error: first second\n"


def test_keyboard_interrupt(monkeypatch, capsys):
    monkeypatch.setattr("omnivo.cli.info.run", _failing(KeyboardInterrupt()))
    assert cli_main.main(["info", "x"]) == cli_main.EXIT_INTERRUPTED
    assert capsys.readouterr().err == "omnivo: error: interrupted\n"


def test_cli_import_loads_no_heavy_package():
    code = (
        "import sys, omnivo.cli.main as m; m.build_parser(); "
        "print(sorted(k for k in ('torch', 'open3d', 'gtsam', 'rerun', 'evo', 'matplotlib') if k in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"


def _env_after_main(env: dict) -> str:
    """OMP_WAIT_POLICY seen inside a fresh process after ``main(["--version"])``."""
    code = ("import os, omnivo.cli.main as m; m.main(['--version']); "
            "print('policy=' + os.environ.get('OMP_WAIT_POLICY', '<unset>'))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, env=env).stdout
    return out.strip().splitlines()[-1]


def test_omp_wait_policy_defaults_to_passive_and_user_value_wins():
    import os

    env = {k: v for k, v in os.environ.items() if k != "OMP_WAIT_POLICY"}
    assert _env_after_main(env) == "policy=PASSIVE"
    assert _env_after_main({**env, "OMP_WAIT_POLICY": "ACTIVE"}) == "policy=ACTIVE"
