#!/usr/bin/env bash
# check_loopback_only.sh CMD...: runs CMD under strace inside the current
# (private) network namespace, with an extra non-loopback, multicast-capable
# interface present, and fails if CMD sent any datagram to an address other
# than 127.0.0.1, or if a single packet left through that interface.
# This is how the default DDS profile (rehab_local) is verified, not assumed.
set -euo pipefail
if [[ "${REHAB_IN_NETNS:-}" != 1 ]]; then
  echo "check_loopback_only: must run inside deploy/netns-exec (a private network namespace)" >&2
  exit 2
fi
command -v strace >/dev/null || { echo "check_loopback_only: strace not installed" >&2; exit 2; }
dev=rehabchk$$
ip link add "$dev" type veth peer name "${dev}p"
trap 'ip link del "$dev" 2>/dev/null || true' EXIT
sysctl -qw "net.ipv6.conf.$dev.disable_ipv6=1" "net.ipv6.conf.${dev}p.disable_ipv6=1" 2>/dev/null || true
ip addr add 10.213.0.1/24 dev "$dev"
ip link set "$dev" multicast on
ip link set "$dev" up
ip link set "${dev}p" up
# /sys shows the host's interfaces after unshare --net; /proc/net is per namespace.
tx_packets() { awk -v d="$1:" '$1 == d { print $11 }' /proc/net/dev; }
tx_before=$(tx_packets "$dev")
trace=$(mktemp)
# --seccomp-bpf: only the traced calls stop the tracee; without it every
# syscall (the control loop's clock_nanosleep at 1 kHz) waits for strace.
strace --seccomp-bpf -f -qq -e trace=sendto,sendmsg,connect -o "$trace" "$@"
tx_after=$(tx_packets "$dev")
total=$(grep -cE 'sin_addr=inet_addr' "$trace" || true)
foreign=$(grep -oE 'sin_addr=inet_addr\("[0-9.]+"\)' "$trace" | grep -v '"127.0.0.1"' | sort | uniq -c || true)
foreign6=$(grep -oE 'sin6_addr=[^,]+' "$trace" | grep -v '::1' | sort | uniq -c || true)
echo "check_loopback_only: $total IPv4 sends/connects, all destinations:"
grep -oE 'sin_addr=inet_addr\("[0-9.]+"\)' "$trace" | sort | uniq -c | sed 's/^/  /'
echo "check_loopback_only: packets out of $dev during the run: $((tx_after - tx_before))"
rm -f "$trace"
if [[ -n "$foreign" || -n "$foreign6" ]]; then
  echo "FAIL: traffic to non-loopback destinations:" >&2
  echo "$foreign $foreign6" >&2
  exit 1
fi
if (( tx_after != tx_before )); then
  echo "FAIL: $((tx_after - tx_before)) packets left through $dev" >&2
  exit 1
fi
if (( total == 0 )); then
  echo "FAIL: no traffic seen at all (is strace tracing the right process?)" >&2
  exit 1
fi
echo "PASS: loopback only"
