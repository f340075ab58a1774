#!/usr/bin/env bash
# Vendor the report's 3D viewer: three.js with its GLTFLoader and OrbitControls bundled by esbuild
# into ONE classic (IIFE, non-module) minified script that defines the global `GreenscapesViewer`
# ({THREE, GLTFLoader, OrbitControls}). report.html inlines it: Chromium blocks ES-module imports
# and fetch() from file:// pages. Both packages come from the npm registry at pinned versions
# (three has no dependencies; esbuild pins its platform binary exactly), so the same versions give
# the same bundle. Writes src/greenscapes/report/vendor/{viewer.bundle.js,LICENSE.three.txt,README.md}.
#
#     bash scripts/vendor_viewer.sh
set -euo pipefail
THREE_VERSION=0.187.0
ESBUILD_VERSION=0.28.2

repo="$(cd "$(dirname "$0")/.." && pwd)"
vendor="$repo/src/greenscapes/report/vendor"
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT

cd "$work"
printf '{"name": "greenscapes-viewer-build", "private": true}\n' > package.json
# --ignore-scripts: esbuild's install script only swaps its launcher for the binary (a speed-up)
npm install --no-audit --no-fund --silent --ignore-scripts --save-exact \
    "three@$THREE_VERSION" "esbuild@$ESBUILD_VERSION"
cat > entry.js <<'EOF'
import * as THREE from "three";
import { GLTFLoader } from "three/examples/jsm/loaders/GLTFLoader.js";
import { OrbitControls } from "three/examples/jsm/controls/OrbitControls.js";
export { THREE, GLTFLoader, OrbitControls };
EOF
mkdir -p "$vendor"
# three's licence heads the bundle, so that every page that inlines it carries the notice
banner="/*! three.js $THREE_VERSION with GLTFLoader and OrbitControls, bundled by scripts/vendor_viewer.sh
$(cat node_modules/three/LICENSE)
*/"
node_modules/.bin/esbuild entry.js --bundle --format=iife --global-name=GreenscapesViewer --minify \
    --target=es2020 --legal-comments=none --charset=utf8 --log-level=warning --banner:js="$banner" \
    --outfile="$vendor/viewer.bundle.js"
if grep -qi '</script' "$vendor/viewer.bundle.js"; then
    echo "viewer.bundle.js contains '</script': it cannot be inlined in an HTML page" >&2
    exit 1
fi
cp node_modules/three/LICENSE "$vendor/LICENSE.three.txt"
sha="$(sha256sum "$vendor/viewer.bundle.js" | cut -d' ' -f1)"
bytes="$(wc -c < "$vendor/viewer.bundle.js")"
cat > "$vendor/README.md" <<EOF
# Vendored 3D viewer of report.html

\`viewer.bundle.js\` is three.js $THREE_VERSION (MIT, \`LICENSE.three.txt\`, also the bundle's first
comment) with \`examples/jsm/loaders/GLTFLoader.js\` and \`examples/jsm/controls/OrbitControls.js\`,
bundled by esbuild $ESBUILD_VERSION into one classic, minified script (IIFE, no ES modules) that
defines the global \`GreenscapesViewer = {THREE, GLTFLoader, OrbitControls}\`. The report page
inlines it, and its scenes as gzipped base64, because Chromium blocks ES-module imports and
\`fetch()\` from \`file://\` pages: the page then works offline, from a mail attachment, with no
request of any kind.

Made by \`bash scripts/vendor_viewer.sh\` (npm packages \`three@$THREE_VERSION\` and
\`esbuild@$ESBUILD_VERSION\` installed into a temporary folder; change the versions there).
$bytes bytes, sha256 \`$sha\`.
EOF
echo "wrote $vendor/viewer.bundle.js ($bytes bytes)"
