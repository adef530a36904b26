#!/usr/bin/env bash
# Refresh requirements.lock, the exact versions tools/setup.sh installs:
#
#   bash tools/lock.sh [--slow]
#
# builds a fresh virtual environment from pyproject.toml's ranges (the newest versions the
# registry serves today, `tools/setup.sh --unlocked`), runs the test suite in it (--slow: the
# slow tests too), and only when it passes writes that environment's versions (pip freeze,
# pip and setuptools included, vdbmold itself left out) to requirements.lock. .venv is not
# touched; the next `bash tools/setup.sh` installs the new lock into it.
set -euo pipefail
cd "$(dirname "$0")/.."
slow=""
for arg in "$@"; do
  case "$arg" in
    --slow) slow=1 ;;
    *) echo "lock: unknown option $arg (use --slow)" >&2; exit 2 ;;
  esac
done
tmp=$(mktemp -d "${TMPDIR:-/tmp}/vdbmold-lock.XXXXXX")
trap 'rm -rf "$tmp"' EXIT
chmod 755 "$tmp"  # reachable by other users, as .venv is (tests/test_cli.py runs vdbmold as nobody)
venv=$tmp/venv
echo "lock: a fresh environment from pyproject.toml's ranges in $venv"
VDBMOLD_VENV=$venv bash tools/setup.sh --quiet --unlocked
echo "lock: the test suite on it"
export VDBMOLD_LOCKING=1  # tests/test_project.py: this environment is not the lock (yet)
if ! "$venv/bin/python" -m pytest -q -p no:cacheprovider; then
  echo "lock: the suite failed with these versions; requirements.lock is unchanged" >&2
  exit 1
fi
if [ -n "$slow" ] && ! "$venv/bin/python" -m pytest -q -p no:cacheprovider -m slow; then
  echo "lock: the slow tests failed with these versions; requirements.lock is unchanged" >&2
  exit 1
fi
{
  echo "# The exact versions the vdbmold test suite passed with; tools/setup.sh installs them."
  echo "# Written by 'bash tools/lock.sh' (do not edit by hand) on $(date -u +%Y-%m-%d), with"
  echo "# $("$venv/bin/python" -c 'import platform; print("Python", platform.python_version(), "on", platform.machine())')"
  echo "# and OpenVDB $("$venv/bin/python" -c 'from vdbmold.io import vdb; print(vdb.library_version())') from the OS package python3-openvdb."
  "$venv/bin/python" -m pip --disable-pip-version-check freeze --all --exclude-editable \
    | grep -iv '^vdbmold[=@ ]' | LC_ALL=C sort -f
} > "$tmp/requirements.lock"
mv "$tmp/requirements.lock" requirements.lock
echo "lock: wrote requirements.lock ($(grep -vc '^#' requirements.lock) packages)"
