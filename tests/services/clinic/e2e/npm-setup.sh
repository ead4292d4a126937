#!/usr/bin/env bash
# ctest fixture: installs the console's browser-test packages, pinned, into
# DIR (<build>/npm/clinic) when missing or of another version:
# playwright-core (drives Debian's chromium) and axe-core (the accessibility
# rules the test runs on every screen, tests/services/clinic/e2e/axe.mjs).
# A prefix of its own: `npm install --no-save` prunes every package of the
# prefix it was not given, so sharing <build>/npm with the review tests'
# packages would remove theirs (and theirs ours).
# Fails clearly (never skips) when node, npm or the network is unavailable.
set -euo pipefail
dir="$1"
packages=(playwright-core@1.66.1 axe-core@4.14.1)
present() {
  for p in "${packages[@]}"; do
    local name=${p%@*} version=${p##*@}
    [[ -f "$dir/node_modules/$name/package.json" ]] || return 1
    grep -q "\"version\": \"$version\"" "$dir/node_modules/$name/package.json" || return 1
  done
}
if present; then
  echo "${packages[*]} present in $dir"
  exit 0
fi
command -v node >/dev/null || { echo "e2e: node is not installed (it comes with the machine)" >&2; exit 1; }
command -v npm >/dev/null || { echo "e2e: npm is not installed (it comes with the machine)" >&2; exit 1; }
mkdir -p "$dir"
if ! npm install --no-save --no-audit --no-fund --prefix "$dir" "${packages[@]}" >&2; then
  echo "e2e: 'npm install ${packages[*]}' failed (no network? inside deploy/netns-exec there is none:" >&2
  echo "     build the target clinic_e2e_deps first, outside the namespace)" >&2
  exit 1
fi
present || { echo "e2e: npm install finished but ${packages[*]} are not in $dir/node_modules" >&2; exit 1; }
