"""``--rerun serve``: the address syntax, the URLs, and a real rerun server that listens on the loopback
address only, refuses busy ports in one line, and leaves its ports free when it stops."""

from __future__ import annotations

import socket
import time

import pytest

from omnivo.errors import InputError
from omnivo.viz import rerun_server as rs

psutil = pytest.importorskip("psutil")


def free_ports(count: int) -> list[int]:
    """``count`` different ports that are free on 127.0.0.1 now."""
    sockets = [socket.socket() for _ in range(count)]
    try:
        for s in sockets:
            s.bind(("127.0.0.1", 0))
        return [s.getsockname()[1] for s in sockets]
    finally:
        for s in sockets:
            s.close()


def listening(ports) -> dict[int, set[str]]:
    """Port → the addresses a socket listens on, for each of ``ports`` that has one."""
    found: dict[int, set[str]] = {}
    for conn in psutil.net_connections(kind="inet"):
        if conn.status == psutil.CONN_LISTEN and conn.laddr.port in ports:
            found.setdefault(conn.laddr.port, set()).add(conn.laddr.ip)
    return found


def server_executable() -> str:
    from omnivo.viz.rerun_view import _server_executable

    return _server_executable()


class TestParseServe:
    @pytest.mark.parametrize("arg, expected", [
        ("", ("127.0.0.1", 9090, 9876)),
        ("9000", ("127.0.0.1", 9000, 9876)),
        ("9000,9001", ("127.0.0.1", 9000, 9001)),
        ("0.0.0.0:9000", ("0.0.0.0", 9000, 9876)),
        ("192.168.1.5:9000,9001", ("192.168.1.5", 9000, 9001)),
        ("[::1]:9000,9001", ("::1", 9000, 9001)),
        ("[::]:9000,9001", ("::", 9000, 9001)),
    ])
    def test_valid(self, arg, expected):
        assert rs.parse_serve(arg) == rs.ServeAddress(*expected)

    @pytest.mark.parametrize("arg, problem", [
        ("9090,9090", "cannot share port 9090"),
        ("9876", "cannot share port 9876"),
        ("http", "the port 'http' is not a number"),
        ("9090,", "the port '' is not a number"),
        ("0", "not in 1–65535"),
        ("9090,70000", "the port 70000 is not in 1–65535"),
        ("localhost:9090", "the host 'localhost' is not an IP address"),
        ("0.0.0.0", "the port '0.0.0.0' is not a number"),
    ])
    def test_invalid(self, arg, problem):
        with pytest.raises(ValueError, match=problem):
            rs.parse_serve(arg)


class TestAddress:
    def test_default_urls(self):
        address = rs.ServeAddress()
        assert not address.exposed and address.exposure_warning() is None
        assert address.grpc_url == "rerun+http://127.0.0.1:9876/proxy"
        assert address.viewer_url == "http://localhost:9090/?url=rerun%2Bhttp%3A%2F%2Flocalhost%3A9876%2Fproxy"

    def test_every_interface(self):
        address = rs.ServeAddress("0.0.0.0", 9000, 9001)
        assert address.exposed
        assert address.grpc_url == "rerun+http://127.0.0.1:9001/proxy"
        assert address.viewer_url.startswith("http://localhost:9000/?url=")
        warning = address.exposure_warning()
        assert warning.startswith("rerun: warning: the web viewer (port 9000) and the recording's gRPC stream "
                                  "(port 9001) listen on every network interface (0.0.0.0)")
        assert "\n" not in warning

    def test_one_interface(self):
        address = rs.ServeAddress("192.168.1.5", 9000, 9001)
        assert address.grpc_url == "rerun+http://192.168.1.5:9001/proxy"
        assert address.viewer_url == "http://192.168.1.5:9000/?url=rerun%2Bhttp%3A%2F%2F192.168.1.5%3A9001%2Fproxy"
        assert "listen on 192.168.1.5:" in address.exposure_warning()

    def test_ipv6_in_brackets(self):
        assert rs.ServeAddress("::", 9000, 9001).grpc_url == "rerun+http://[::1]:9001/proxy"
        assert rs.ServeAddress("::1").exposure_warning() is None


class TestServer:
    def test_listens_on_loopback_only_and_frees_its_ports(self):
        web, grpc = free_ports(2)
        server = rs.RerunServer(rs.ServeAddress(web_port=web, grpc_port=grpc), server_executable())
        try:
            assert server.running()
            assert listening({web, grpc}) == {web: {"127.0.0.1"}, grpc: {"127.0.0.1"}}
        finally:
            server.stop()
        assert not server.running()
        assert listening({web, grpc}) == {}
        server.stop()  # a second stop does nothing

    @pytest.mark.parametrize("busy_one", ["web viewer", "gRPC"])
    def test_busy_port_is_one_line(self, busy_one):
        with socket.socket() as busy:
            busy.bind(("127.0.0.1", 0))
            busy.listen()
            port, other = busy.getsockname()[1], free_ports(1)[0]
            web, grpc = (port, other) if busy_one == "web viewer" else (other, port)
            with pytest.raises(InputError) as error:
                rs.RerunServer(rs.ServeAddress(web_port=web, grpc_port=grpc), server_executable())
        message = str(error.value)
        assert message.startswith(f"--rerun serve: the {busy_one} port {port} is not free on 127.0.0.1")
        assert "\n" not in message and "serve:WEB_PORT,GRPC_PORT" in message
        assert listening({other}) == {}

    def test_server_that_stops_is_an_error(self, tmp_path):
        failing = tmp_path / "rerun"
        failing.write_text("#!/bin/sh\necho 'Error: Address already in use (os error 98)' >&2\nexit 1\n")
        failing.chmod(0o755)
        web, grpc = free_ports(2)
        with pytest.raises(InputError, match=r"^--rerun serve: the rerun server stopped: "
                                             r"Error: Address already in use \(os error 98\)$"):
            rs.RerunServer(rs.ServeAddress(web_port=web, grpc_port=grpc), str(failing))

    def test_server_that_never_listens_is_stopped(self, tmp_path, monkeypatch):
        silent = tmp_path / "rerun"
        silent.write_text("#!/bin/sh\nexec sleep 60\n")
        silent.chmod(0o755)
        monkeypatch.setattr(rs, "START_TIMEOUT_S", 0.3)
        web, grpc = free_ports(2)
        start = time.monotonic()
        with pytest.raises(InputError, match=rf"did not listen on ports \[{web}, {grpc}\] within 0.3 s: no output"):
            rs.RerunServer(rs.ServeAddress(web_port=web, grpc_port=grpc), str(silent))
        assert time.monotonic() - start < rs.STOP_TIMEOUT_S
