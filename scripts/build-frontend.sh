#!/usr/bin/env bash
# Builds the browser frontend into backend/sheetgauge/static, which the server serves at /.
# The app is plain ES modules (frontend/src); the libraries' dist files are copied from
# node_modules, installed with `npm ci` from the committed package-lock.json (npm registry
# only). Runs inside `make run` and `make test`; does nothing when its inputs are unchanged.
set -euo pipefail
cd "$(dirname "$0")/.."
FE=frontend
OUT=backend/sheetgauge/static
NM=$FE/node_modules

stamp_of() { # hash of every input of the build
  { cat "$FE/package.json" "$FE/package-lock.json" "$0"
    find "$FE/src" -type f | LC_ALL=C sort | while read -r f; do echo "$f"; cat "$f"; done
  } | sha1sum | cut -c1-16
}
want=$(stamp_of)
if [ -f "$OUT/.build-stamp" ] && [ "$(cat "$OUT/.build-stamp")" = "$want" ]; then
  exit 0
fi

lock=$(sha1sum "$FE/package-lock.json" | cut -c1-16)
if [ ! -f "$NM/.sg-lock" ] || [ "$(cat "$NM/.sg-lock")" != "$lock" ]; then
  if ! command -v npm >/dev/null 2>&1; then
    echo "build-frontend: npm is not installed (Node.js 20 with npm is needed to build the frontend)" >&2
    exit 1
  fi
  echo "build-frontend: npm ci"
  (cd "$FE" && npm ci --no-audit --no-fund --loglevel=error)
  echo "$lock" > "$NM/.sg-lock"
fi

tmp=$(mktemp -d "${OUT%/*}/.static-build.XXXXXX")
trap 'rm -rf "$tmp"' EXIT
cp -R "$FE/src/." "$tmp/"
mkdir -p "$tmp/vendor/openseadragon"
cp "$NM/openseadragon/build/openseadragon/openseadragon.min.js" "$tmp/vendor/openseadragon/"
cp -R "$NM/openseadragon/build/openseadragon/images" "$tmp/vendor/openseadragon/"
cp "$NM/openseadragon/LICENSE.txt" "$tmp/vendor/openseadragon/LICENSE.txt" 2>/dev/null || true
cp "$NM/uplot/dist/uPlot.esm.js" "$NM/uplot/dist/uPlot.min.css" "$tmp/vendor/"
cp "$NM/uplot/LICENSE" "$tmp/vendor/uPlot.LICENSE" 2>/dev/null || true
echo "$want" > "$tmp/.build-stamp"
rm -rf "$OUT"
mv "$tmp" "$OUT"
trap - EXIT
chmod -R a+rX "$OUT"
echo "build-frontend: built $OUT ($(find "$OUT" -type f | wc -l) files)"
