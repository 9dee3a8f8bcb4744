#!/usr/bin/env bash
# Write constraints.txt: the exact versions installed in .venv, omnivo itself left out.
# Run it after the tests passed on that .venv (README "Updating the pins"); tools/setup_env.sh
# installs with these constraints, so a fresh machine gets what was tested.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."

frozen="$(.venv/bin/python -m pip freeze --exclude-editable | grep -v '^#')"
if grep -q ' @ ' <<<"$frozen"; then
    echo "freeze_constraints: error: .venv has packages installed from a file or URL, not an index:" >&2
    grep ' @ ' <<<"$frozen" >&2
    exit 1
fi
{
    echo "# The exact versions CI tests: pip freeze of .venv by tools/freeze_constraints.sh (omnivo left out)."
    echo "# Local version labels (torch's +cpu) are dropped: OMNIVO_TORCH_SPEC chooses the build of that version."
    echo "# tools/setup_env.sh installs with '-c constraints.txt'; pyproject.toml's lower bounds equal these pins."
    sed -E 's/\+[A-Za-z0-9.]+$//' <<<"$frozen"
} > constraints.txt
echo "freeze_constraints: wrote constraints.txt ($(grep -vc '^#' constraints.txt) packages)"
