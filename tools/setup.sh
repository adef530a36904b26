#!/usr/bin/env bash
# Set up vdbmold on Debian/Ubuntu: OS packages, a virtual environment in .venv, the package.
# Idempotent: a second run checks and does nothing it need not. Works as root or with sudo.
set -euo pipefail
cd "$(dirname "$0")/.."
quiet=""
[ "${1:-}" = "--quiet" ] && quiet="-q"
say() { [ -n "$quiet" ] || echo "setup: $*"; }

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
if [ ! -x .venv/bin/python ]; then
  say "creating .venv"
  "$PY" -m venv .venv
fi

# 3. The package and its Python dependencies (again only when pyproject.toml changed).
stamp=.venv/.vdbmold-installed
want=$(sha256sum pyproject.toml | cut -d' ' -f1)
if [ ! -f "$stamp" ] || [ "$(cat "$stamp")" != "$want" ]; then
  say "installing vdbmold and its dependencies"
  log=$(mktemp)
  if ! { .venv/bin/python -m pip install --upgrade pip && .venv/bin/python -m pip install -e '.[test]'; } >"$log" 2>&1; then
    cat "$log"; rm -f "$log"; echo "setup: pip install failed (log above)" >&2; exit 1
  fi
  rm -f "$log"
  echo "$want" > "$stamp"
fi

# 4. Only OpenVDB's module from the system site-packages, not the rest of them.
site=$(.venv/bin/python -c 'import sysconfig; print(sysconfig.get_paths()["purelib"])')
for so in /usr/lib/python3/dist-packages/pyopenvdb*.so /usr/lib/python3/dist-packages/openvdb*.so; do
  [ -e "$so" ] || continue
  ln -sf "$so" "$site/$(basename "$so")"
done

# 5. Fail here, loudly, if OpenVDB and numpy do not work together.
.venv/bin/python -c 'from vdbmold import vdb; vdb.openvdb(); print("setup: OpenVDB", vdb.library_version(), "ok")' \
  | { [ -n "$quiet" ] && cat >/dev/null || cat; }
