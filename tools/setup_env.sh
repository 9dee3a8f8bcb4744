#!/usr/bin/env bash
# Set up .venv for omnivo on a fresh machine; a no-op (< 1 s) when nothing changed.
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

if [[ -x "$VENV/bin/python" && -f "$STAMP" && "$(cat "$STAMP")" == "$want" ]]; then
    echo "setup: .venv is up to date"
    exit 0
fi

die() { echo "setup: error: $*" >&2; exit 1; }
[[ -n "$TORCH_SPEC" ]] || die "$CONSTRAINTS has no torch== line (or set OMNIVO_TORCH_SPEC)"

# libusb-1.0 is needed by open3d at import time.
ldconfig_bin="$(command -v ldconfig || echo /sbin/ldconfig)"
# (a here-string, not a pipe: grep -q closing early would fail the pipe under pipefail)
if ! grep -q libusb-1.0 <<<"$("$ldconfig_bin" -p 2>/dev/null || true)"; then
    if [[ "$(id -u)" == 0 ]]; then
        echo "setup: installing libusb-1.0-0 (needed by open3d)"
        export DEBIAN_FRONTEND=noninteractive
        apt-get install -y libusb-1.0-0 || { apt-get update && apt-get install -y libusb-1.0-0; }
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
echo "setup: installing omnivo and its dependencies (pip install -c $CONSTRAINTS -e .[dev])"
"${pip[@]}" -c "$CONSTRAINTS" -e ".[dev]"
echo "$want" > "$STAMP"
echo "setup: done"
