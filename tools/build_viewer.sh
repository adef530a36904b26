#!/usr/bin/env bash
# Rebuild vdbmold/report/viewer/three-bundle.min.js (the three.js of the report's 3D view) from the npm
# registry: three and esbuild at the exact versions of tools/viewer/package.json, installed into a
# temporary folder, bundled into one minified classic script. Only needed to change the versions;
# the bundle is committed, so installing or running vdbmold needs neither node nor npm.
set -euo pipefail
cd "$(dirname "$0")/.."
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
cp tools/viewer/package.json tools/viewer/entry.js "$work/"
(cd "$work" && npm install --no-audit --no-fund --silent --no-package-lock)
three=$(node -p "require('$work/node_modules/three/package.json').version")
esb=$("$work/node_modules/.bin/esbuild" --version)
"$work/node_modules/.bin/esbuild" "$work/entry.js" --bundle --minify --format=iife --legal-comments=eof \
  --log-level=warning --outfile="$work/out.js"
{ echo "/* three.js r$(echo "$three" | cut -d. -f2) (npm package three@$three, MIT, LICENSE-three.txt beside this file) with GLTFLoader and"
  echo "   OrbitControls, bundled by esbuild $esb from tools/viewer/entry.js (tools/build_viewer.sh) */"
  cat "$work/out.js"; } > vdbmold/report/viewer/three-bundle.min.js
cp "$work/node_modules/three/LICENSE" vdbmold/report/viewer/LICENSE-three.txt
echo "built vdbmold/report/viewer/three-bundle.min.js: three $three, esbuild $esb, $(wc -c < vdbmold/report/viewer/three-bundle.min.js) bytes"
