#!/usr/bin/env bash
# check_loopback_only.sh CMD...: runs CMD inside the current (private)
# network namespace, with an extra non-loopback, multicast-capable interface
# present, and fails if any IPv4 packet was sent to an address other than
# 127.0.0.1 (any IPv6 packet to other than ::1), or if a single packet left
# through that interface. This is how the default DDS profile (rehab_local)
# is verified, not assumed.
# The sends are counted by netfilter rules on the namespace's output hook,
# not traced: tracing the processes (strace, even with --seccomp-bpf) stops
# their threads on every send and made the device's 1 kHz loop overrun on a
# loaded machine (thousands of late cycles a minute), which is not what the
# check is about.
set -euo pipefail
if [[ "${REHAB_IN_NETNS:-}" != 1 ]]; then
  echo "check_loopback_only: must run inside deploy/netns-exec (a private network namespace)" >&2
  exit 2
fi
command -v nft >/dev/null || { echo "check_loopback_only: nft (nftables) not installed" >&2; exit 2; }
dev=rehabchk$$
table=rehabchk$$
ip link add "$dev" type veth peer name "${dev}p"
trap 'ip link del "$dev" 2>/dev/null || true; nft delete table inet "$table" 2>/dev/null || true' EXIT
sysctl -qw "net.ipv6.conf.$dev.disable_ipv6=1" "net.ipv6.conf.${dev}p.disable_ipv6=1" 2>/dev/null || true
ip addr add 10.213.0.1/24 dev "$dev"
ip link set "$dev" multicast on
ip link set "$dev" up
ip link set "${dev}p" up
# Every locally generated packet of this namespace passes the output hook:
# one counter per kind of destination (rule order = the order read below).
nft add table inet "$table"
nft add chain inet "$table" out '{ type filter hook output priority 0; policy accept; }'
nft add rule inet "$table" out ip daddr 127.0.0.1 counter
nft add rule inet "$table" out ip daddr != 127.0.0.1 counter
nft add rule inet "$table" out ip6 daddr ::1 counter
nft add rule inet "$table" out ip6 daddr != ::1 counter
# /sys shows the host's interfaces after unshare --net; /proc/net is per namespace.
tx_packets() { awk -v d="$1:" '$1 == d { print $11 }' /proc/net/dev; }
tx_before=$(tx_packets "$dev")
rc=0
"$@" || rc=$?
tx_after=$(tx_packets "$dev")
read -r local4 foreign4 local6 foreign6 < <(nft -j list chain inet "$table" out | python3 -c '
import json, sys
rules = [x["rule"] for x in json.load(sys.stdin)["nftables"] if "rule" in x]
print(*[next(e["counter"]["packets"] for e in r["expr"] if "counter" in e) for r in rules])')
echo "check_loopback_only: packets sent to 127.0.0.1: $local4, to other IPv4 addresses: $foreign4, to ::1: $local6, to other IPv6 addresses: $foreign6"
echo "check_loopback_only: packets out of $dev during the run: $((tx_after - tx_before))"
((rc == 0)) || { echo "FAIL: the command exited with status $rc" >&2; exit "$rc"; }
if ((foreign4 + foreign6 > 0)); then
  echo "FAIL: $((foreign4 + foreign6)) packets to non-loopback destinations" >&2
  exit 1
fi
if ((tx_after != tx_before)); then
  echo "FAIL: $((tx_after - tx_before)) packets left through $dev" >&2
  exit 1
fi
if ((local4 + local6 == 0)); then
  echo "FAIL: no traffic seen at all (are the counters on the right namespace?)" >&2
  exit 1
fi
echo "PASS: loopback only"
