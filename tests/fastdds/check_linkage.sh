#!/usr/bin/env bash
# check_linkage.sh BUILD_DIR LIBDIR [ELF...]: every ELF file of BUILD_DIR that
# loads libfastrtps (executables, shared libraries, tests), and each ELF given,
# resolves it to LIBDIR (the patched Fast DDS), never to Debian's copy: both
# have the SONAME libfastrtps.so.2.9, so a missing RUNPATH loads Debian's
# unpatched library without any error. Prints each offender; exit 1 if any,
# or if no file loads libfastrtps at all (the check would prove nothing).
set -euo pipefail
build=${1:?usage: check_linkage.sh BUILD_DIR LIBDIR [ELF...]}
libdir=${2:?usage: check_linkage.sh BUILD_DIR LIBDIR [ELF...]}
shift 2
libdir=$(realpath "$libdir")

files=("$@")
while IFS= read -r -d '' f; do
  # ELF magic; skips scripts, objects (.o are not executable) and data.
  [[ $(head -c 4 "$f" | od -An -c | tr -d ' ') == '177ELF' ]] && files+=("$f")
# The packages' staging and installed copies (build/_CPack_Packages,
# build/package/root) load the private copy in their own lib/rehablink:
# test_deploy_packages checks those.
done < <(find "$build" \( -path '*/CMakeFiles' -o -path "$build/_CPack_Packages" -o -path "$build/package" \) -prune \
           -o -type f \( -perm -u+x -o -name '*.so*' \) -print0)

checked=0 bad=0
for f in "${files[@]}"; do
  line=$(ldd "$f" 2>/dev/null | grep -E '^\s*libfastrtps\.so' || true)
  [[ -n $line ]] || continue
  checked=$((checked + 1))
  path=$(awk '{print $3}' <<<"$line")
  if [[ $path == "not" || -z $path ]]; then
    echo "NOT FOUND  $f: $line"; bad=$((bad + 1)); continue
  fi
  if [[ $(dirname "$(realpath "$path")") != "$libdir" ]]; then
    echo "WRONG LIB  $f loads $path (not $libdir)"; bad=$((bad + 1))
  fi
done
echo "check_linkage: $checked ELF files load libfastrtps, $bad not from $libdir"
((checked > 0)) || { echo "check_linkage: no ELF file under $build loads libfastrtps"; exit 1; }
((bad == 0))
