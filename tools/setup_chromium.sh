#!/usr/bin/env bash
# Chromium for the report's browser test (tests/test_report.py::test_report_in_headless_chromium):
# Debian's package `chromium` (/usr/bin/chromium). Idempotent; works as root or with sudo.
# The test drives it with the Python package playwright (the [test] extra), never a browser of
# playwright's own.
set -euo pipefail
if ! dpkg -s chromium >/dev/null 2>&1 || [ ! -x /usr/bin/chromium ]; then
  sudo=""
  [ "$(id -u)" -eq 0 ] || sudo="sudo"
  [ "${1:-}" = "--quiet" ] || echo "setup: installing chromium"
  $sudo apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq chromium >/dev/null
fi
[ -x /usr/bin/chromium ] || { echo "setup: /usr/bin/chromium is missing after installing chromium" >&2; exit 1; }
