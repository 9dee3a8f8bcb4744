#!/usr/bin/env bash
# Set up .venv for omnivo on a fresh machine; a no-op (< 1 s) when nothing changed.
#
#   tools/setup_env.sh          what `make demo` needs
#   tools/setup_env.sh --test   also Chromium, for the real-browser test of `--rerun serve` (`make test`)
#
#   OMNIVO_TORCH_SPEC  pip arguments for torch (default: constraints.txt's torch pin, "torch==2.13.0"),
#                      installed before everything else, e.g. "torch==2.13.0 --index-url <a CUDA wheel index>".
#   PYTHON             interpreter for a new .venv (default python3, needs >= 3.11).
#
# Everything after torch is installed with constraints.txt: the exact versions CI tests.
# The install is skipped when .venv/.omnivo-setup-stamp holds the hash of pyproject.toml,
# constraints.txt and the torch spec; delete the stamp (or .venv) to force a reinstall.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."

VENV=.venv
CONSTRAINTS=constraints.txt
TORCH_SPEC="${OMNIVO_TORCH_SPEC:-$(grep -m1 '^torch==' "$CONSTRAINTS" || true)}"
PYTHON="${PYTHON:-python3}"
STAMP="$VENV/.omnivo-setup-stamp"
want="$( { cat pyproject.toml "$CONSTRAINTS"; printf '%s\n' "$TORCH_SPEC"; } | sha256sum | cut -d' ' -f1)"
for_tests=0
case "${1:-}" in
    "") ;;
    --test) for_tests=1 ;;
    *) echo "setup: error: unknown option $1 (expected nothing or --test)" >&2; exit 1 ;;
esac

die() { echo "setup: error: $*" >&2; exit 1; }
[[ -n "$TORCH_SPEC" ]] || die "$CONSTRAINTS has no torch== line (or set OMNIVO_TORCH_SPEC)"

# apt_install PACKAGE: as root, with the package lists fetched first where they are missing or stale.
apt_install() {
    export DEBIAN_FRONTEND=noninteractive
    apt-get install -y "$1" || { apt-get update && apt-get install -y "$1"; }
}

# Chromium (Debian's package) opens the web viewer in tests/viz/test_rerun_server.py; checked before
# the stamp, so that a machine whose .venv is up to date still gets it.
if [[ "$for_tests" == 1 ]] && ! command -v chromium >/dev/null; then
    if [[ "$(id -u)" == 0 ]]; then
        echo "setup: installing chromium (the real-browser test of --rerun serve)"
        apt_install chromium || echo "setup: warning: chromium could not be installed, so the real-browser" \
                                     "test will be skipped" >&2
    else
        echo "setup: chromium is missing, so the real-browser test will be skipped; install it with" \
             "'sudo apt-get install chromium'" >&2
    fi
fi

if [[ -x "$VENV/bin/python" && -f "$STAMP" && "$(cat "$STAMP")" == "$want" ]]; then
    echo "setup: .venv is up to date"
    exit 0
fi

# libusb-1.0 is needed by open3d at import time.
ldconfig_bin="$(command -v ldconfig || echo /sbin/ldconfig)"
# (a here-string, not a pipe: grep -q closing early would fail the pipe under pipefail)
if ! grep -q libusb-1.0 <<<"$("$ldconfig_bin" -p 2>/dev/null || true)"; then
    if [[ "$(id -u)" == 0 ]]; then
        echo "setup: installing libusb-1.0-0 (needed by open3d)"
        apt_install libusb-1.0-0
    else
        die "libusb-1.0 is missing (open3d needs it); install it, e.g. 'sudo apt-get install libusb-1.0-0', and rerun"
    fi
fi

if [[ ! -x "$VENV/bin/python" ]]; then
    command -v "$PYTHON" >/dev/null || die "$PYTHON not found; install Python >= 3.11 or set PYTHON=/path/to/python3"
    "$PYTHON" -c 'import sys; sys.exit(sys.version_info < (3, 11))' \
        || die "$("$PYTHON" --version 2>&1) is too old; omnivo needs Python >= 3.11 (set PYTHON=...)"
    echo "setup: creating $VENV with $("$PYTHON" --version 2>&1)"
    "$PYTHON" -m venv "$VENV"
fi

pip=("$VENV/bin/python" -m pip install --progress-bar off)
echo "setup: installing $TORCH_SPEC"
# shellcheck disable=SC2086  # the spec may carry pip options (word splitting wanted)
"${pip[@]}" $TORCH_SPEC
echo "setup: installing omnivo and its dependencies (pip install -c $CONSTRAINTS -e .[dev,cluster])"
"${pip[@]}" -c "$CONSTRAINTS" -e ".[dev,cluster]"
echo "$want" > "$STAMP"
echo "setup: done"
