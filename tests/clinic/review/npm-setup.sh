#!/usr/bin/env bash
# npm-setup.sh DIR [--soft]: installs the npm packages the review e2e tests use
# (@mcap/core and fzstd to read exported MCAP files with their zstd chunks,
# @foxglove/omgidl-parser and @foxglove/omgidl-serialization to decode their
# OMG IDL / CDR messages, @foxglove/schemas for Foxglove's own definitions,
# playwright-core to drive the system Chromium), and those of the live
# bridge's test (@foxglove/ws-protocol, Foxglove's WebSocket protocol client,
# over ws, a WebSocket for node) into DIR/node_modules, unless they are
# there already.
# --soft (used at build time): never fails the build, only warns; the e2e test
# then fails with this script's message.
set -uo pipefail
dir=${1:?usage: npm-setup.sh DIR [--soft]}
soft=${2:-}
packages=(@mcap/core fzstd @foxglove/omgidl-parser @foxglove/omgidl-serialization @foxglove/schemas playwright-core
          @foxglove/ws-protocol ws)
present() {
  for p in "${packages[@]}"; do [[ -f "$dir/node_modules/$p/package.json" ]] || return 1; done
}
present && exit 0
fail() {
  echo "npm-setup: $*" >&2
  [[ "$soft" == --soft ]] && exit 0
  exit 1
}
command -v node >/dev/null || fail "node not found: install nodejs (it brings npm)"
command -v npm >/dev/null || fail "npm not found: install nodejs (it brings npm)"
mkdir -p "$dir" || fail "cannot create $dir"
cd "$dir" || fail "cannot enter $dir"
if ! timeout 300 npm install --no-save --no-audit --no-fund --loglevel=error "${packages[@]}" >"$dir/npm-install.log" 2>&1; then
  fail "npm install ${packages[*]} failed (registry unreachable?): see $dir/npm-install.log"
fi
present || fail "npm install finished but ${packages[*]} are missing in $dir/node_modules"
