#!/usr/bin/env bash
# Rebuild src/mobman/viz/web/three.min.js: the parts of three.js the report's 3D view uses
# (src/mobman/viz/web/three-entry.js) and OrbitControls, as one IIFE defining window.THREE.
#
#   scripts/build_three_bundle.sh
#
# Needs node and npm (registry access); the pinned versions are below. The bundle is in the
# repository, so installing mobman needs none of this.
set -euo pipefail
cd "$(dirname "$0")/.."
THREE=0.160.1
ESBUILD=0.28.2
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
cp src/mobman/viz/web/three-entry.js "$work/entry.js"
(cd "$work" && npm init -y >/dev/null && npm install --silent "three@$THREE" "esbuild@$ESBUILD" &&
    npx esbuild entry.js --bundle --minify --format=iife --global-name=THREE --legal-comments=none \
        --target=es2020 --outfile=bundle.js)
out=src/mobman/viz/web/three.min.js
{
    printf '/**\n * three.js %s (https://threejs.org), the parts in three-entry.js, with OrbitControls;\n' "$THREE"
    printf ' * bundled by esbuild %s (scripts/build_three_bundle.sh).\n *\n' "$ESBUILD"
    sed 's/^/ * /; s/ *$//' "$work/node_modules/three/LICENSE"
    printf ' */\n'
    cat "$work/bundle.js"
} > "$out"
if grep -qi '</script' "$out"; then echo "build_three_bundle.sh: the bundle contains </script" >&2; exit 1; fi
echo "wrote $out ($(wc -c < "$out") bytes)"
