#!/usr/bin/env bash
# Rebuild goalgrasp/export/assets/vendor/three.bundle.min.js (the three.js the HTML viewer inlines) from
# the npm registry, with pinned versions, and copy three's MIT licence beside it.
#
#   tools/build_three_bundle.sh            # needs node >= 18 and npm; network at build time only
#
# The bundle is one minified IIFE that sets window.THREE (the names listed in
# tools/three_entry.js) and window.OrbitControls; three.js's @license comment stays at its end.
# Nothing is fetched when the page is viewed: goalgrasp.export.viewer inlines the bundle.
set -euo pipefail

THREE_VERSION=0.187.0
ESBUILD_VERSION=0.28.2

here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
assets="$here/../goalgrasp/export/assets/vendor"
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT

cd "$work"
npm init -y >/dev/null
npm install --no-audit --no-fund --save-exact "three@$THREE_VERSION" "esbuild@$ESBUILD_VERSION" \
    >/dev/null
cp "$here/three_entry.js" entry.js
mkdir -p "$assets"
npx --no-install esbuild entry.js --bundle --minify --format=iife --target=es2020 \
    --legal-comments=eof --log-level=warning --outfile="$assets/three.bundle.min.js"
cp node_modules/three/LICENSE "$assets/THREE_LICENSE"
echo "three $THREE_VERSION, esbuild $ESBUILD_VERSION: $(wc -c <"$assets/three.bundle.min.js") bytes" \
    "-> $assets/three.bundle.min.js"
