"""``--rerun serve``: rerun's web viewer and gRPC server, on the loopback address unless asked otherwise.

The in-process ``rerun.serve_web_viewer`` of rerun-sdk 0.46 listens on every network interface and
takes no bind address, so the live view runs rerun's own server instead: the ``rerun`` executable
of the wheel with ``--serve-web --bind HOST --port GRPC_PORT --web-viewer-port WEB_PORT``, in a
session of its own, which the recording stream connects to over gRPC.  A small watchdog process
between the two stops the server when omnivo ends in any way (even killed: its pipe closes), so no
server is left listening::

    address = parse_serve("")              # ServeAddress("127.0.0.1", 9090, 9876)
    server = RerunServer(address, executable)   # InputError (one line) if it cannot listen
    recording.connect_grpc(address.grpc_url)
    ...
    server.stop()                           # the ports are free again afterwards
"""

from __future__ import annotations

import ipaddress
import os
import re
import signal
import socket
import subprocess
import sys
import tempfile
import time
import urllib.parse
import weakref
from dataclasses import dataclass

from omnivo.errors import InputError

DEFAULT_HOST = "127.0.0.1"
"""The bind address of ``serve`` without a host: this machine only."""
DEFAULT_WEB_PORT = 9090
DEFAULT_GRPC_PORT = 9876
"""rerun's own defaults for the web viewer and the gRPC server."""
SERVE_SYNTAX = "serve[:[HOST:]WEB_PORT[,GRPC_PORT]]"
MAX_PORT = 65535
START_TIMEOUT_S = 15.0
"""How long the server may take to listen on both ports."""
START_POLL_S = 0.05
CONNECT_TIMEOUT_S = 0.5
STOP_TIMEOUT_S = 5.0
"""How long the server may take to exit after SIGTERM before it is killed."""
LOOPBACK = {4: ipaddress.ip_address(DEFAULT_HOST), 6: ipaddress.ip_address("::1")}
TERMINAL_COLOUR = re.compile(r"\x1b\[[0-9;]*m")
WATCHDOG = (
    "import os, subprocess, sys, threading\n"
    "server = subprocess.Popen(sys.argv[1:])\n"
    "threading.Thread(target=lambda: (os.read(0, 1), server.terminate()), daemon=True).start()\n"
    "os._exit(server.wait())\n"
)
"""``python -c WATCHDOG COMMAND…``: runs COMMAND until it exits or stdin (a pipe from omnivo) closes."""


@dataclass(frozen=True)
class ServeAddress:
    """Where ``serve`` listens: the bind address and the ports of the web viewer and the gRPC stream."""

    host: str = DEFAULT_HOST
    web_port: int = DEFAULT_WEB_PORT
    grpc_port: int = DEFAULT_GRPC_PORT

    @property
    def ip(self) -> ipaddress.IPv4Address | ipaddress.IPv6Address:
        return ipaddress.ip_address(self.host)

    @property
    def exposed(self) -> bool:
        """True when other machines can connect (the host is not a loopback address)."""
        return not self.ip.is_loopback

    @property
    def connect_host(self) -> str:
        """The IP this machine connects to: the host, or the loopback IP for an every-interface bind."""
        return str(LOOPBACK[self.ip.version] if self.ip.is_unspecified else self.ip)

    @property
    def _browser_host(self) -> str:
        """The host of the viewer's URL: ``localhost`` where that reaches the server (127.0.0.1, ::1,
        every interface), else the host's IP."""
        connect = ipaddress.ip_address(self.connect_host)
        return "localhost" if connect in LOOPBACK.values() else _url_host(str(connect))

    @property
    def grpc_url(self) -> str:
        """The URL the recording stream connects to."""
        return _grpc_url(_url_host(self.connect_host), self.grpc_port)

    @property
    def viewer_url(self) -> str:
        """The web viewer's URL, with the gRPC stream it opens."""
        host = self._browser_host
        grpc = urllib.parse.quote(_grpc_url(host, self.grpc_port), safe="")
        return f"http://{host}:{self.web_port}/?url={grpc}"

    @property
    def cors_origin(self) -> str | None:
        """The origin of the viewer's page where rerun's gRPC server would refuse it (it accepts
        localhost by default): the page's, or any host on the web port for an every-interface bind
        (a browser on another machine opens the page on this machine's address)."""
        if self.ip.is_unspecified:
            return f"http://*:{self.web_port}"
        host = self._browser_host
        return None if host == "localhost" else f"http://{host}:{self.web_port}"

    def exposure_warning(self) -> str | None:
        """The line that says what other machines can reach (None for a loopback address)."""
        if not self.exposed:
            return None
        where = f"every network interface ({self.host})" if self.ip.is_unspecified else self.host
        return (f"rerun: warning: the web viewer (port {self.web_port}) and the recording's gRPC stream "
                f"(port {self.grpc_port}) listen on {where}: anyone who can reach this machine can watch "
                f"the cameras and the map while it serves")


def parse_serve(arg: str) -> ServeAddress:
    """The part of ``--rerun serve:ARG`` after the colon ('' for plain ``serve``) → :class:`ServeAddress`.

    ARG is ``[HOST:]WEB_PORT[,GRPC_PORT]``: HOST an IP address (default 127.0.0.1; IPv6 may be in
    brackets), ports 1–65535 and different.  ValueError with the problem otherwise.
    """
    if not arg:
        return ServeAddress()
    host, sep, ports = arg.rpartition(":")
    host = host.strip("[]") if sep else DEFAULT_HOST
    try:
        ipaddress.ip_address(host)
    except ValueError:
        raise ValueError(f"the host {host!r} is not an IP address (0.0.0.0 = every interface)") from None
    web, comma, grpc = ports.partition(",")
    web_port = _port(web)
    grpc_port = _port(grpc) if comma else DEFAULT_GRPC_PORT
    if web_port == grpc_port:
        raise ValueError(f"the web viewer and the gRPC stream cannot share port {web_port}: "
                         f"give two ports, serve:WEB_PORT,GRPC_PORT")
    return ServeAddress(host, web_port, grpc_port)


def _url_host(ip: str) -> str:
    return f"[{ip}]" if ":" in ip else ip


def _grpc_url(host: str, port: int) -> str:
    return f"rerun+http://{host}:{port}/proxy"


def _port(text: str) -> int:
    if not text.isdigit():
        raise ValueError(f"the port {text!r} is not a number")
    if not 1 <= int(text) <= MAX_PORT:
        raise ValueError(f"the port {text} is not in 1–{MAX_PORT}")
    return int(text)


class RerunServer:
    """rerun's web viewer and gRPC server, in a process of its own, listening on ``address``.

    The constructor returns once both ports accept connections; a port that is not free (or a
    server that stops or does not listen in time) is an InputError.  ``stop()`` ends the process
    group (SIGTERM, SIGKILL after :data:`STOP_TIMEOUT_S`) and closes its log; it runs once, at the
    latest when the object is collected or Python exits.
    """

    def __init__(self, address: ServeAddress, executable: str):
        self.address = address
        check_ports_free(address)
        self._log = tempfile.TemporaryFile()
        command = [executable, "--serve-web", "--bind", address.host, "--port", str(address.grpc_port),
                   "--web-viewer-port", str(address.web_port)]
        if address.cors_origin:
            command += ["--cors-allow-origin", address.cors_origin]
        self._process = subprocess.Popen([sys.executable, "-c", WATCHDOG, *command], stdin=subprocess.PIPE,
                                         stdout=self._log, stderr=subprocess.STDOUT, start_new_session=True)
        self.stop = weakref.finalize(self, _stop, self._process, self._log)
        try:
            self._wait_listening()
        except BaseException:
            self.stop()
            raise

    def running(self) -> bool:
        return self._process.poll() is None

    def _wait_listening(self) -> None:
        address = self.address
        deadline = time.monotonic() + START_TIMEOUT_S
        pending = [address.web_port, address.grpc_port]
        while pending:
            if not self.running():
                raise InputError(f"--rerun serve: the rerun server stopped: {self._last_log_line()}")
            if time.monotonic() > deadline:
                raise InputError(f"--rerun serve: the rerun server did not listen on ports {pending} within "
                                 f"{START_TIMEOUT_S:g} s: {self._last_log_line()}")
            pending = [port for port in pending if not _accepts(address, port)]
            if pending:
                time.sleep(START_POLL_S)

    def _last_log_line(self) -> str:
        """The server's last line of output, without terminal colours ('no output' if none)."""
        self._log.seek(0)
        lines = [line for line in self._log.read().decode(errors="replace").splitlines() if line.strip()]
        return TERMINAL_COLOUR.sub("", lines[-1]).strip() if lines else "no output"


def check_ports_free(address: ServeAddress) -> None:
    """InputError naming ``--rerun serve`` when the web viewer's or the gRPC port cannot be bound."""
    _check_port_free(address, address.web_port, "the web viewer port")
    _check_port_free(address, address.grpc_port, "the gRPC port")


def _check_port_free(address: ServeAddress, port: int, what: str) -> None:
    """InputError naming ``--rerun serve`` when ``port`` cannot be bound on the address's host."""
    family = socket.AF_INET6 if address.ip.version == 6 else socket.AF_INET
    with socket.socket(family, socket.SOCK_STREAM) as probe:
        probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            probe.bind((address.host, port))
        except OSError as e:
            raise InputError(f"--rerun serve: {what} {port} is not free on {address.host} ({e.strerror}); "
                             f"another viewer or server may be running: stop it, or pick other ports with "
                             f"serve:WEB_PORT,GRPC_PORT") from None


def _accepts(address: ServeAddress, port: int) -> bool:
    """Whether something listens on ``port`` where the recording stream connects."""
    try:
        with socket.create_connection((address.connect_host, port), timeout=CONNECT_TIMEOUT_S):
            return True
    except OSError:
        return False


def _stop(process: subprocess.Popen, log) -> None:
    process.stdin.close()
    if process.poll() is None:
        _signal_group(process.pid, signal.SIGTERM)
        try:
            process.wait(STOP_TIMEOUT_S)
        except subprocess.TimeoutExpired:
            _signal_group(process.pid, signal.SIGKILL)
            process.wait()
    # the watchdog has exited; its server (same process group) may still be closing its sockets
    if not _group_gone(process.pid, STOP_TIMEOUT_S):
        _signal_group(process.pid, signal.SIGKILL)
        _group_gone(process.pid, STOP_TIMEOUT_S)
    log.close()


def _group_gone(pgid: int, timeout_s: float) -> bool:
    """Wait until no process of the group ``pgid`` is left (at most ``timeout_s``) → whether none is."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        try:
            os.killpg(pgid, 0)
        except ProcessLookupError:
            return True
        time.sleep(START_POLL_S)
    return False


def _signal_group(pid: int, signum: int) -> None:
    try:
        os.killpg(pid, signum)
    except ProcessLookupError:
        pass
