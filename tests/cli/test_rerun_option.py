"""``--rerun serve…`` on the command line: documented in --help; equal or busy ports are one-line
errors before anything runs."""

from __future__ import annotations

import socket
from pathlib import Path

import pytest

from omnivo.cli.main import main

SAMPLE = Path(__file__).resolve().parents[2] / "sequences" / "sample"


def run_with(tmp_path, mode: str):
    return main(["run", str(SAMPLE), "--out", str(tmp_path / "out"), "--quiet", "--rerun", mode])


def one_error_line(capsys) -> str:
    err = capsys.readouterr().err
    assert err.startswith("omnivo: error: --rerun") and err.count("\n") == 1, err
    return err


def test_help_names_both_ports_and_the_host(capsys):
    assert main(["run", "--help"]) == 0
    text = " ".join(capsys.readouterr().out.split())
    for words in ("'serve:WEB_PORT,GRPC_PORT'", "'serve:HOST:WEB_PORT[,GRPC_PORT]'", "127.0.0.1 only",
                  "0.0.0.0 = every network interface"):
        assert words in text


@pytest.mark.parametrize("mode, problem", [
    ("serve:9100,9100", "cannot share port 9100"),
    ("serve:9876", "cannot share port 9876"),
    ("serve:localhost:9100", "the host 'localhost' is not an IP address"),
])
def test_bad_serve_mode(tmp_path, capsys, mode, problem):
    assert run_with(tmp_path, mode) == 2
    assert problem in one_error_line(capsys)
    assert not (tmp_path / "out").exists()


def test_busy_port(tmp_path, capsys):
    pytest.importorskip("rerun")
    with socket.socket() as busy:
        with socket.socket() as spare:
            spare.bind(("127.0.0.1", 0))
            web = spare.getsockname()[1]
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        port = busy.getsockname()[1]
        assert run_with(tmp_path, f"serve:{web},{port}") == 2
    err = one_error_line(capsys)
    assert f"the gRPC port {port} is not free on 127.0.0.1" in err and "Traceback" not in err
    assert not (tmp_path / "out").exists()
