#!/usr/bin/env bash
# State-sample latency side by side: the device's publishing path against raw
# Fast DDS (same sample size, same QoS), per transport, with RehabLink's
# patched Fast DDS and with Debian's unpatched one, runs interleaved
# (ABAB: each repetition alternates library and side order) so that the
# machine's load hits every column alike. Inside a private network
# namespace (deploy/netns-exec).
#   tests/bench/run_bench_dds_latency.sh [PATCHED_BUILD] [UNPATCHED_BUILD|-] [REPS] [SAMPLES] [TRANSPORTS]
# PATCHED_BUILD: configured with -DREHAB_USE_PATCHED_FASTDDS=ON (default: build),
# UNPATCHED_BUILD: with -DREHAB_USE_PATCHED_FASTDDS=OFF (default: build-unpatched;
# "-": the patched library only). Both need: cmake --build DIR --target bench_dds_latency
# REPS (3) repetitions of SAMPLES (10000) samples at 1 kHz after a 2 s warm-up;
# TRANSPORTS (shm,udp): shm = bench_shm, udp = bench_udp
# (tests/bench/dds_latency_profiles.xml), local = rehab_local (both; the
# device's default). Run files stay in $REHAB_BENCH_OUT (default: a new
# directory under /tmp). The raw writer runs at SCHED_FIFO
# $REHAB_BENCH_RAW_PRIORITY (default 70, the device publisher thread's
# default; 0: normal scheduling), the subscriber process at SCHED_FIFO
# $REHAB_BENCH_SUBSCRIBER_PRIORITY (default 0: normal scheduling, as a
# clinic-side reader; a priority is a diagnostic that keeps other
# processes' load off the reading side); $REHAB_BENCH_PLATFORM_ARGS go to the
# platform runs (e.g. "--publisher-spin-us 0", "--publisher-priority 0").
# $REHAB_BENCH_SIDES (default "platform raw") may add raw-state: raw Fast
# DDS again, with the device's own keyed DeviceState type instead of the
# keyless one (what the type itself costs, apart from the platform).
set -euo pipefail
here=$(cd "$(dirname "$0")/../.." && pwd)
if [[ "${REHAB_IN_NETNS:-}" != 1 ]]; then
  exec "$here/deploy/netns-exec" "$0" "$@"
fi
patched=${1:-$here/build}
unpatched=${2:-$here/build-unpatched}
reps=${3:-3}
samples=${4:-10000}
transports=${5:-shm,udp}
out=${REHAB_BENCH_OUT:-$(mktemp -d /tmp/bench_dds_latency.XXXXXX)}
mkdir -p "$out"
extra=$here/tests/bench/dds_latency_profiles.xml
raw_priority=${REHAB_BENCH_RAW_PRIORITY:-70}
sub_priority=${REHAB_BENCH_SUBSCRIBER_PRIORITY:-0}
read -r -a platform_args <<<"${REHAB_BENCH_PLATFORM_ARGS:-}"
read -r -a all_sides <<<"${REHAB_BENCH_SIDES:-platform raw}"

declare -A bin
bin[patched]=$patched/bench/bench_dds_latency
libs=(patched)
if [[ "$unpatched" != - ]]; then
  bin[unpatched]=$unpatched/bench/bench_dds_latency
  libs+=(unpatched)
fi
for lib in "${libs[@]}"; do
  if [[ ! -x "${bin[$lib]}" ]]; then
    echo "run_bench_dds_latency: ${bin[$lib]} missing: cmake --build $(dirname "$(dirname "${bin[$lib]}")") --target bench_dds_latency" >&2
    exit 1
  fi
done

echo "bench_dds_latency: $(date -u +%FT%TZ), $(nproc) CPUs, load average $(cut -d' ' -f1-3 /proc/loadavg)"
echo "runs: $reps x ${#libs[@]} libraries x {${all_sides[*]}} x {$transports}, $samples samples each at 1 kHz; files in $out"
echo "raw writer SCHED_FIFO priority $raw_priority; platform options: ${platform_args[*]:-(the defaults of the device)}"
for lib in "${libs[@]}"; do
  echo "$lib: ${bin[$lib]}"
  echo "  ldd: $(ldd "${bin[$lib]}" | grep -o 'libfastrtps[^ ]* => [^ ]*' | head -1)"
  echo "  runpath: $(readelf -d "${bin[$lib]}" | sed -n 's/.*(\(RUNPATH\|RPATH\)).*\[\(.*\)\]/\2/p' | head -1)"
done

profile_of() {
  case $1 in
    shm) echo bench_shm ;;
    udp) echo bench_udp ;;
    local) echo rehab_local ;;
    *) echo "run_bench_dds_latency: unknown transport $1 (shm, udp, local)" >&2; exit 64 ;;
  esac
}

IFS=, read -r -a trs <<<"$transports"
for ((rep = 1; rep <= reps; ++rep)); do
  # ABAB: odd repetitions start with the first library and the platform,
  # even ones with the last library and raw Fast DDS.
  order=("${libs[@]}")
  sides=("${all_sides[@]}")
  if ((rep % 2 == 0)); then
    order=()
    for ((i = ${#libs[@]} - 1; i >= 0; --i)); do order+=("${libs[$i]}"); done
    sides=()
    for ((i = ${#all_sides[@]} - 1; i >= 0; --i)); do sides+=("${all_sides[$i]}"); done
  fi
  for tr in "${trs[@]}"; do
    profile=$(profile_of "$tr")
    for lib in "${order[@]}"; do
      for side in "${sides[@]}"; do
        f=$out/${lib}_${tr}_${side}_${rep}.txt
        if [[ $side == raw* ]]; then args=(--raw-priority "$raw_priority"); else args=("${platform_args[@]}"); fi
        printf 'rep %d %-9s %-4s %-8s load %s: ' "$rep" "$lib" "$tr" "$side" "$(cut -d' ' -f1 /proc/loadavg)"
        args+=(--subscriber-priority "$sub_priority")
        if ! "${bin[$lib]}" --side "$side" --profile "$profile" --profiles-extra "$extra" --samples "$samples" \
          --warmup-s 2 --out "$f" "${args[@]}" >"$f.log" 2>&1; then
          echo "FAILED (see $f.log)"
          cat "$f.log" >&2
          exit 1
        fi
        grep -h 'platform stages\|raw stages' "$f.log" || echo
      done
    done
  done
done
"${bin[patched]}" --summarize "$out"/*_*_*_*.txt
echo
echo "load average at the end: $(cut -d' ' -f1-3 /proc/loadavg)"
