#!/usr/bin/env bash
# Set up vdbmold on Debian/Ubuntu: OS packages, a virtual environment in .venv, the package.
# Python packages come at the exact versions of requirements.lock (the ones the test suite
# passed with; `bash tools/lock.sh` refreshes it).
# Idempotent: a second run checks and does nothing it need not. Works as root or with sudo.
#
#   bash tools/setup.sh [--quiet] [--unlocked]
#
# --unlocked installs the newest versions pyproject.toml's ranges allow instead of the lock
# (tools/lock.sh does, in a venv of its own). VDBMOLD_VENV=DIR puts the environment in DIR
# instead of .venv.
set -euo pipefail
cd "$(dirname "$0")/.."
quiet=""
locked=1
for arg in "$@"; do
  case "$arg" in
    --quiet) quiet="-q" ;;
    --unlocked) locked="" ;;
    *) echo "setup: unknown option $arg (use --quiet, --unlocked)" >&2; exit 2 ;;
  esac
done
say() { [ -n "$quiet" ] || echo "setup: $*"; }
VENV=${VDBMOLD_VENV:-.venv}
LOCK=requirements.lock

# 1. OS packages: OpenVDB's Python module (OpenVDB 10 on Debian 12) and venv support.
need=()
for pkg in python3-openvdb python3-venv; do
  dpkg -s "$pkg" >/dev/null 2>&1 || need+=("$pkg")
done
if [ ${#need[@]} -gt 0 ]; then
  sudo=""
  [ "$(id -u)" -eq 0 ] || sudo="sudo"
  say "installing ${need[*]}"
  $sudo apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq "${need[@]}" >/dev/null
fi

# 2. The virtual environment, on the system Python that python3-openvdb was built for.
PY=/usr/bin/python3
if [ ! -x "$VENV/bin/python" ]; then
  say "creating $VENV"
  "$PY" -m venv "$VENV"
fi

# 3. The package and its Python dependencies (again only when pyproject.toml, the lock or this
#    script changed). pip and setuptools come from the lock too, and the package is built with
#    them (no build isolation), so nothing the install uses floats.
stamp=$VENV/.vdbmold-installed
if [ -n "$locked" ]; then
  [ -f "$LOCK" ] || { echo "setup: $LOCK is missing (bash tools/lock.sh writes it)" >&2; exit 1; }
  want=$(cat pyproject.toml "$LOCK" tools/setup.sh | sha256sum | cut -d' ' -f1)
  constraint=(-c "$LOCK")
else
  want="unlocked $(cat pyproject.toml tools/setup.sh | sha256sum | cut -d' ' -f1)"
  constraint=(--upgrade)
fi
if [ ! -f "$stamp" ] || [ "$(cat "$stamp")" != "$want" ]; then
  say "installing vdbmold and its dependencies${locked:+ (versions of $LOCK)}"
  log=$(mktemp)
  pip=("$VENV/bin/python" -m pip --disable-pip-version-check)
  if ! { "${pip[@]}" install "${constraint[@]}" pip setuptools \
         && "${pip[@]}" install "${constraint[@]}" --no-build-isolation -e '.[test]'; } >"$log" 2>&1; then
    cat "$log"; rm -f "$log"; echo "setup: pip install failed (log above)" >&2; exit 1
  fi
  rm -f "$log"
  if [ -n "$locked" ]; then
    # packages an older lock (or a hand install) left that this lock does not have
    extra=$("$VENV/bin/python" - "$LOCK" <<'PY'
import re, sys
from importlib import metadata
canon = lambda n: re.sub(r"[-_.]+", "-", n).lower()
pins = {canon(l.split("#")[0].split("==")[0].strip()) for l in open(sys.argv[1]) if "==" in l.split("#")[0]}
print(" ".join(sorted({d.metadata["Name"] for d in metadata.distributions()
                       if canon(d.metadata["Name"]) not in pins | {"vdbmold"}})))
PY
)
    if [ -n "$extra" ]; then
      say "removing packages $LOCK does not list: $extra"
      "${pip[@]}" uninstall -y -q $extra
    fi
  fi
  echo "$want" > "$stamp"
fi

# 4. Only OpenVDB's module from the system site-packages, not the rest of them.
site=$("$VENV/bin/python" -c 'import sysconfig; print(sysconfig.get_paths()["purelib"])')
for so in /usr/lib/python3/dist-packages/pyopenvdb*.so /usr/lib/python3/dist-packages/openvdb*.so; do
  [ -e "$so" ] || continue
  ln -sf "$so" "$site/$(basename "$so")"
done

# 5. Fail here, loudly, if OpenVDB and numpy do not work together.
"$VENV/bin/python" -c 'from vdbmold.io import vdb; vdb.openvdb(); print("setup: OpenVDB", vdb.library_version(), "ok")' \
  | { [ -n "$quiet" ] && cat >/dev/null || cat; }

# 6. Compile every numba kernel the default design and the common options use into numba's cache
#    (`vdbmold selftest`: a few small designs through every stage, each checked), so that the
#    first real design runs as fast as the second. Again only when the code or the install changed.
selftest_stamp=$VENV/.vdbmold-selftest
code=$( { cat "$stamp"; find vdbmold -name '*.py' -print0 | sort -z | xargs -0 cat; } | sha256sum | cut -d' ' -f1)
if [ ! -f "$selftest_stamp" ] || [ "$(cat "$selftest_stamp")" != "$code" ]; then
  say "compiling the kernels (vdbmold selftest)"
  "$VENV/bin/vdbmold" selftest ${quiet:+--quiet} || { echo "setup: vdbmold selftest failed (above)" >&2; exit 1; }
  echo "$code" > "$selftest_stamp"
fi
say "ready in ${SECONDS} s"
