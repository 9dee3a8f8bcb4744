"""``--rerun serve``: the address syntax, the URLs, and a real rerun server that listens on the loopback
address only, refuses busy ports in one line, and leaves its ports free when it stops."""

from __future__ import annotations

import base64
import fcntl
import json
import os
import select
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import cv2
import numpy as np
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

    @pytest.mark.parametrize("host, origin", [
        ("127.0.0.1", None), ("::1", None), ("127.0.0.2", "http://127.0.0.2:9000"),
        ("192.168.1.5", "http://192.168.1.5:9000"), ("0.0.0.0", "http://*:9000"), ("::", "http://*:9000"),
    ])
    def test_cors_origin_beyond_localhost(self, host, origin):
        assert rs.ServeAddress(host, 9000, 9001).cors_origin == origin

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


# --- a real browser on `omnivo run … --rerun serve` ------------------------------------------------

ROOT = Path(__file__).resolve().parents[2]
SAMPLE = ROOT / "sequences" / "sample"
FRAMES = 3
CHROMIUM_NAMES = ("chromium", "chromium-browser")
CHROMIUM_FLAGS = ("--headless", "--no-sandbox", "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
                  "--no-first-run", "--window-size=1120,700")
"""Software rendering (no GPU); --no-sandbox because CI runs as root."""
RUN_TIMEOUT_S = 90.0
"""Until omnivo says it is still serving (3 frames and the map: about 10 s on 2 shared cores)."""
LOAD_TIMEOUT_S = 60.0
"""Until the page shows the recording (about 15 s with software rendering)."""
STOP_TIMEOUT_S = 30.0
CDP_TIMEOUT_S = 30.0
COLOURED_MIN = 0.03
"""Share of strongly coloured pixels that shows the recording.  Measured: rerun's Welcome page 0.5 %
(also what a page refused by the gRPC server's CORS check shows), its loading screen 0 %, the page
with the recording but no image decoded yet 0.7 %, the loaded 3-frame recording without the map
6.1 % in this window (6.5 % at 1280 × 800), with the map 10.7 % (1280 × 800)."""
SETTLED_CHANGE = 0.002
"""Two screenshots whose coloured shares differ by less than this show a settled page."""
SATURATION_MIN, VALUE_MIN = 80, 60
"""A strongly coloured pixel (OpenCV HSV, 0–255)."""
OMNIVO_WITH_CTRL_C = ("import signal, sys; signal.signal(signal.SIGINT, signal.default_int_handler); "
                      "from omnivo.cli.main import main; sys.exit(main())")
"""``omnivo`` that takes SIGINT as Ctrl-C even where the test runner was started with SIGINT ignored."""
STILL_SERVING = "rerun: still serving at "


def chromium_executable() -> str:
    found = next(filter(None, map(shutil.which, CHROMIUM_NAMES)), None)
    if found is None:
        pytest.skip("Chromium is not installed, so the real-browser test of --rerun serve cannot run "
                    "(tools/setup_env.sh --test installs it: apt-get install chromium)")
    return found


class DevTools:
    """Headless Chromium driven over ``--remote-debugging-pipe`` (NUL-terminated JSON on fds 3 and 4)."""

    def __init__(self, executable: str, url: str, profile: Path):
        commands_r, self._commands_w = os.pipe()
        self._replies_r, replies_w = os.pipe()
        # above fd 9, so that bash can move them to 3 and 4 without clobbering either
        high = [fcntl.fcntl(fd, fcntl.F_DUPFD_CLOEXEC, 10) for fd in (commands_r, replies_w)]
        for fd in (commands_r, replies_w):
            os.close(fd)
        moves = f'exec "$@" 3<&{high[0]} 4>&{high[1]} {high[0]}<&- {high[1]}>&-'
        self.process = subprocess.Popen(
            ["bash", "-c", moves, "bash", executable, *CHROMIUM_FLAGS, "--remote-debugging-pipe",
             f"--user-data-dir={profile}", url],
            pass_fds=high, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        for fd in high:
            os.close(fd)
        self._buffer, self._next_id = b"", 0
        page = next(t for t in self.call("Target.getTargets")["targetInfos"] if t["type"] == "page")
        self._session = self.call("Target.attachToTarget", targetId=page["targetId"], flatten=True)["sessionId"]

    def call(self, method: str, session: str | None = None, **params) -> dict:
        self._next_id += 1
        message = {"id": self._next_id, "method": method, "params": params}
        if session:
            message["sessionId"] = session
        os.write(self._commands_w, json.dumps(message).encode() + b"\0")
        deadline = time.monotonic() + CDP_TIMEOUT_S
        while True:
            raw, nul, rest = self._buffer.partition(b"\0")
            if nul:
                self._buffer = rest
                reply = json.loads(raw)
                if reply.get("id") == self._next_id:
                    assert "error" not in reply, reply["error"]
                    return reply["result"]
                continue
            ready, _, _ = select.select([self._replies_r], [], [], max(0.0, deadline - time.monotonic()))
            chunk = os.read(self._replies_r, 1 << 20) if ready else b""
            assert chunk, f"Chromium did not answer {method} (exit status {self.process.poll()})"
            self._buffer += chunk

    def screenshot(self) -> bytes:
        return base64.b64decode(self.call("Page.captureScreenshot", session=self._session, format="png")["data"])

    def close(self) -> None:
        try:
            self.call("Browser.close")
            self.process.wait(STOP_TIMEOUT_S)
        finally:
            if self.process.poll() is None:
                self.process.kill()
                self.process.wait()
            os.close(self._commands_w)
            os.close(self._replies_r)


def coloured_share(png: bytes) -> float:
    """Share of the screenshot's pixels that are strongly coloured (the UI itself is white and grey)."""
    hsv = cv2.cvtColor(cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_COLOR), cv2.COLOR_BGR2HSV)
    return float(np.mean((hsv[..., 1] > SATURATION_MIN) & (hsv[..., 2] > VALUE_MIN)))


def wait_for_line(process: subprocess.Popen, prefix: str, timeout_s: float) -> list[str]:
    """omnivo's stdout lines up to the first that starts with ``prefix`` (AssertionError on timeout
    or exit)."""
    lines: list[str] = []
    found = threading.Event()

    def read():
        for line in process.stdout:
            lines.append(line.rstrip("\n"))
            if line.startswith(prefix):
                found.set()
                return

    threading.Thread(target=read, daemon=True).start()
    assert found.wait(timeout_s), f"omnivo did not print {prefix!r} in {timeout_s:.0f} s: {lines}"
    return lines


def test_browser_shows_the_served_recording(tmp_path):
    browser_executable = chromium_executable()
    web, grpc = free_ports(2)
    stderr = tmp_path / "stderr.txt"
    command = [sys.executable, "-c", OMNIVO_WITH_CTRL_C, "run", str(SAMPLE), "--out", str(tmp_path / "out"),
               "--max-frames", str(FRAMES), "--no-map", "--quiet", "--rerun", f"serve:{web},{grpc}"]
    with stderr.open("w") as err:
        omnivo = subprocess.Popen(command, cwd=ROOT, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                                  stderr=err, text=True)
    try:
        lines = wait_for_line(omnivo, STILL_SERVING, RUN_TIMEOUT_S)
        url = lines[-1].removeprefix(STILL_SERVING).split(";")[0]
        assert url == rs.ServeAddress(web_port=web, grpc_port=grpc).viewer_url
        assert listening({web, grpc}) == {web: {"127.0.0.1"}, grpc: {"127.0.0.1"}}

        browser = DevTools(browser_executable, url, tmp_path / "profile")
        try:
            deadline, share = time.monotonic() + LOAD_TIMEOUT_S, None
            while True:  # until the recording shows and the picture settles (the images decode last)
                png = browser.screenshot()
                share, previous = coloured_share(png), share
                settled = previous is not None and abs(share - previous) < SETTLED_CHANGE
                if (share >= COLOURED_MIN and settled) or time.monotonic() > deadline:
                    break
                time.sleep(1)
        finally:
            browser.close()
        (tmp_path / "viewer.png").write_bytes(png)
        assert share >= COLOURED_MIN, f"the page did not show the recording: see {tmp_path / 'viewer.png'}"

        omnivo.send_signal(signal.SIGINT)
        assert omnivo.wait(STOP_TIMEOUT_S) == 0
    finally:
        if omnivo.poll() is None:
            omnivo.kill()
            omnivo.wait()
    assert "Traceback" not in stderr.read_text()
    assert listening({web, grpc}) == {}
    for port in (web, grpc):
        with socket.socket() as s:
            s.bind(("127.0.0.1", port))
