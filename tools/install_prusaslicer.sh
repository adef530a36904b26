#!/usr/bin/env bash
# PrusaSlicer for `vdbmold design --slice` and `vdbmold slice OUT` (vdbmold/parts/slicing.py) and
# the slow test that slices every printed part (tests/test_slicing.py): Debian's package
# `prusa-slicer` (/usr/bin/prusa-slicer, 2.5 on bookworm). Idempotent; works as root or with sudo.
# Not part of tools/setup.sh, which stays fast: without a slicer a design gives an estimate.
set -euo pipefail
if ! dpkg -s prusa-slicer >/dev/null 2>&1 || ! command -v prusa-slicer >/dev/null 2>&1; then
  sudo=""
  [ "$(id -u)" -eq 0 ] || sudo="sudo"
  [ "${1:-}" = "--quiet" ] || echo "setup: installing prusa-slicer"
  $sudo apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq --no-install-recommends prusa-slicer >/dev/null
fi
command -v prusa-slicer >/dev/null 2>&1 || { echo "setup: prusa-slicer is missing after installing it" >&2; exit 1; }
[ "${1:-}" = "--quiet" ] || echo "setup: $(prusa-slicer --help 2>/dev/null | awk '/^PrusaSlicer/ && !n {print; n=1}')"
