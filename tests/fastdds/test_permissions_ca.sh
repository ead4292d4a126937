#!/usr/bin/env bash
# test_permissions_ca.sh PROBE: which permissions CA Fast DDS 2.9.1 trusts
# (deploy/fastdds/README.md, the CVE table: CVE-2025-24807, CVE-2023-24010).
#
# A PKI made with deploy/security/rehab-pki, then bundles of device dev-1
# whose governance and permissions are signed by other CAs. Each bundle is
# handed to rehab-dds-probe (PROBE), which creates a secure participant:
# the access-control plugin verifies both documents against the bundle's
# permissions_ca.pem as it verifies a remote participant's permissions
# (the same store and the same PKCS7_verify), so a refused bundle is one
# whose documents no participant of ours would accept from a peer either.
# The peer's side is checked too: a participant whose permissions are
# signed by a foreign CA (and which trusts that CA itself) matches none of
# our endpoints, beside a control that does.
#   * the bundle as issued: accepted (the control);
#   * permissions signed by another PKI's permissions CA: refused;
#   * documents signed by a permissions CA that has expired, or is not yet
#     valid (CVE-2025-24807: upstream versions that check the S/MIME
#     signature only accept an expired permissions CA): refused;
#   * a permissions CA that is not self-signed, the chain in
#     permissions_ca.pem (CVE-2025-24807: such a file crashed upstream's
#     fixed versions' predecessors): accepted, no crash; only the
#     intermediate in the file: refused, no crash.
#   * documents signed by our own permissions CA that the access-control
#     parsers must refuse without crashing (patch 0020, CVE-2026-45094/5/6):
#     permissions whose root has no child (<dds/>), a grant whose
#     <not_after/> is empty, a governance topic rule whose
#     <topic_expression/> is empty: refused (unpatched: SIGSEGV).
# Inside deploy/netns-exec (label dds).
set -euo pipefail
PROBE=${1:?usage: test_permissions_ca.sh PROBE}
here=$(cd "$(dirname "$0")" && pwd)
pki_tool="$here/../../deploy/security/rehab-pki"
[[ "${REHAB_IN_NETNS:-}" == 1 ]] || { echo "run inside deploy/netns-exec" >&2; exit 1; }
unset REHAB_DDS_SECURITY_DIR REHAB_DDS_REQUIRE_SECURITY REHAB_DISCOVERY_SERVER REHAB_DDS_PEERS REHAB_DDS_TCP_PORT \
  REHAB_DDS_PROFILE REHAB_DDS_IDENTITY_CA REHAB_DDS_CERTIFICATE REHAB_DDS_PRIVATE_KEY REHAB_DDS_PERMISSIONS_CA \
  REHAB_DDS_GOVERNANCE REHAB_DDS_PERMISSIONS ROS_DISCOVERY_SERVER
w=$(mktemp -d -t rehab-perm-ca.XXXXXX)
pids=()
cleanup() {
  local p
  for p in "${pids[@]}"; do kill "$p" 2>/dev/null || true; done
  wait 2>/dev/null || true
  rm -rf "$w"
}
trap cleanup EXIT
failures=0
ok() { echo "ok   - $*"; }
fail() { echo "FAIL - $*"; failures=$((failures + 1)); }

# ---- the PKIs
m="$w/main" f="$w/foreign"
"$pki_tool" init --pki "$m" >/dev/null
"$pki_tool" governance --pki "$m" >/dev/null
"$pki_tool" identity --pki "$m" --role device --device-id dev-1 >/dev/null
"$pki_tool" identity --pki "$m" --role clinic >/dev/null
"$pki_tool" init --pki "$f" --org "RehabLink Clinic" >/dev/null
d1="$m/identities/device-dev-1"

# A CA of openssl's own making, dates given: ca NAME CN START END [ISSUER]
# (YYYYmmddHHMMSSZ; self-signed without ISSUER, else issued by ISSUER's key).
ca() {
  local name=$1 cn=$2 start=$3 end=$4 issuer=${5:-} d="$w/ca-$1"
  mkdir -p "$d"
  : >"$d/index.txt"
  openssl rand -hex 16 >"$d/serial"
  cat >"$d/ca.cnf" <<EOF
[ca]
default_ca = d
[d]
database = $d/index.txt
new_certs_dir = $d
serial = $d/serial
default_md = sha256
policy = p
unique_subject = no
copy_extensions = none
[p]
organizationName = optional
commonName = supplied
[req]
distinguished_name = dn
[dn]
[v3_ca]
basicConstraints = critical, CA:TRUE
keyUsage = critical, keyCertSign, cRLSign, digitalSignature
subjectKeyIdentifier = hash
EOF
  openssl genpkey -algorithm EC -pkeyopt ec_paramgen_curve:P-256 -out "$d/key.pem" 2>/dev/null
  openssl req -new -key "$d/key.pem" -subj "/O=RehabLink Clinic/CN=$cn" -config "$d/ca.cnf" -out "$d/csr.pem"
  if [[ -z "$issuer" ]]; then
    openssl ca -batch -config "$d/ca.cnf" -selfsign -keyfile "$d/key.pem" -in "$d/csr.pem" -out "$d/cert.pem" \
      -startdate "$start" -enddate "$end" -extensions v3_ca -notext 2>/dev/null
  else
    local i="$w/ca-$issuer"
    openssl ca -batch -config "$d/ca.cnf" -cert "$i/cert.pem" -keyfile "$i/key.pem" -in "$d/csr.pem" \
      -out "$d/cert.pem" -startdate "$start" -enddate "$end" -extensions v3_ca -notext 2>/dev/null
  fi
}
# dev-1's bundle with its documents signed by another signer:
# bundle NAME SIGNER_CERT SIGNER_KEY PERMISSIONS_CA_FILE
bundle() {
  local b="$w/bundle-$1"
  cp -r "$d1" "$b"
  openssl smime -sign -text -in "$m/governance.xml" -out "$b/governance.p7s" -signer "$2" -inkey "$3" -md sha256
  openssl smime -sign -text -in "$d1/permissions.xml" -out "$b/permissions.p7s" -signer "$2" -inkey "$3" -md sha256
  cp "$4" "$b/permissions_ca.pem"
}
now=$(date -u +%s)
stamp() { date -u -d "@$(($now + $1 * 86400))" +%Y%m%d%H%M%SZ; }

ca valid "permissions CA (valid)" "$(stamp -1)" "$(stamp 400)"
bundle valid "$w/ca-valid/cert.pem" "$w/ca-valid/key.pem" "$w/ca-valid/cert.pem"
ca expired "permissions CA (expired)" "$(stamp -400)" "$(stamp -30)"
bundle expired "$w/ca-expired/cert.pem" "$w/ca-expired/key.pem" "$w/ca-expired/cert.pem"
ca future "permissions CA (not yet valid)" "$(stamp 30)" "$(stamp 400)"
bundle future "$w/ca-future/cert.pem" "$w/ca-future/key.pem" "$w/ca-future/cert.pem"
ca root "permissions root CA" "$(stamp -1)" "$(stamp 400)"
ca inter "permissions intermediate CA" "$(stamp -1)" "$(stamp 300)" root
cat "$w/ca-inter/cert.pem" "$w/ca-root/cert.pem" >"$w/chain.pem"
bundle chain "$w/ca-inter/cert.pem" "$w/ca-inter/key.pem" "$w/chain.pem"
bundle inter-only "$w/ca-inter/cert.pem" "$w/ca-inter/key.pem" "$w/ca-inter/cert.pem"
# Our permissions CA in the file, the permissions signed by the foreign one.
b="$w/bundle-foreign-signed"
cp -r "$d1" "$b"
openssl smime -sign -text -in "$d1/permissions.xml" -out "$b/permissions.p7s" \
  -signer "$f/ca/permissions_ca.pem" -inkey "$f/ca/permissions_ca.key" -md sha256
# A stolen dev-1 key and certificate with clinic-like permissions of its own
# making: signed by the foreign permissions CA, which its bundle trusts.
b="$w/bundle-forged"
cp -r "$d1" "$b"
sed -e 's#CN=clinic,OU=clinic#CN=device-dev-1,OU=device#' "$m/identities/clinic/permissions.xml" >"$b/permissions.xml"
openssl smime -sign -text -in "$b/permissions.xml" -out "$b/permissions.p7s" \
  -signer "$f/ca/permissions_ca.pem" -inkey "$f/ca/permissions_ca.key" -md sha256
openssl smime -sign -text -in "$m/governance.xml" -out "$b/governance.p7s" \
  -signer "$f/ca/permissions_ca.pem" -inkey "$f/ca/permissions_ca.key" -md sha256
cp "$f/ca/permissions_ca.pem" "$b/permissions_ca.pem"

# Documents our permissions CA signs that the parsers must refuse (0020).
malformed() {  # malformed NAME FILE.p7s XML: dev-1's bundle with FILE replaced by XML, signed by our CA
  local b="$w/bundle-$1"
  cp -r "$d1" "$b"
  printf '%s\n' "$3" >"$b/doc.xml"
  "$pki_tool" sign --pki "$m" "$b/doc.xml" "$b/$2" >/dev/null
}
malformed empty-root permissions.p7s '<?xml version="1.0" encoding="UTF-8"?><dds/>'
malformed empty-not-after permissions.p7s "$(sed -e 's#<not_after>[^<]*</not_after>#<not_after/>#' "$d1/permissions.xml")"
malformed empty-topic-expression governance.p7s \
  "$(sed -e '0,/<topic_expression>[^<]*<\/topic_expression>/s##<topic_expression/>#' "$m/governance.xml")"
grep -q '<not_after/>' "$w/bundle-empty-not-after/doc.xml" || fail "set-up: no <not_after> in dev-1's permissions"
grep -q '<topic_expression/>' "$w/bundle-empty-topic-expression/doc.xml" || fail "set-up: no <topic_expression> in the governance"

# ---- local validation
S="--profile rehab_local_secure"
run() {  # run DIR: the probe's exit code and output in $rc and $out
  rc=0
  out=$("$PROBE" $S --security-dir "$1" --duration 0.1 2>&1) || rc=$?
}
accepted() {
  run "$2"
  if ((rc == 0)); then ok "$1: accepted"; else fail "$1: expected the participant to start, got exit $rc: $(tail -c 300 <<<"$out")"; fi
}
refused() {  # refused WHAT DIR [PATTERN]: exit 3, the probe's "DDS-Security refused this identity" (a crash: > 128)
  run "$2"
  if ((rc == 3)) && [[ "$out" == *"DDS-Security refused this identity"* && "$out" == *"${3:-}"* ]]; then ok "$1: refused"
  else fail "$1: expected the participant to be refused (exit 3), got exit $rc: $(tail -c 300 <<<"$out")"; fi
}
accepted "dev-1's bundle as issued" "$d1"
refused "permissions signed by another PKI's permissions CA" "$w/bundle-foreign-signed"
accepted "documents signed by another valid permissions CA, trusted by the bundle (the next two's control)" "$w/bundle-valid"
refused "documents signed by an expired permissions CA" "$w/bundle-expired"
refused "documents signed by a permissions CA not yet valid" "$w/bundle-future"
accepted "an intermediate permissions CA, the chain in permissions_ca.pem" "$w/bundle-chain"
refused "an intermediate permissions CA alone in permissions_ca.pem (no root)" "$w/bundle-inter-only"
accepted "the forged bundle trusting its own (foreign) CA starts" "$w/bundle-forged"
refused "permissions whose root element is empty (<dds/>)" "$w/bundle-empty-root"
refused "permissions with an empty <not_after/>" "$w/bundle-empty-not-after"
refused "governance with an empty <topic_expression/>" "$w/bundle-empty-topic-expression"

# ---- remote validation: our clinic against a legitimate and a forged dev-1
bg() { local n=$1; shift; "$PROBE" "$@" >"$w/$n.log" 2>&1 & pids+=($!); }
max_matched() {  # max_matched NAME KIND TOPIC
  sed 's/\x1b\[[0-9;]*m//g' "$w/$1.log" |
    awk -v k="$2" -v t="$3" 'BEGIN{m=0}$2=="matched"&&$3==k&&$4==t{split($5,a,"=");if(a[2]>m)m=a[2]}END{print m}'
}
T=6
bg clinic $S --security-dir "$m/identities/clinic" --pub rehab/prescription@device/dev-1 --duration $T
bg dev1 $S --security-dir "$d1" --sub rehab/prescription@device/dev-1 --duration $T
bg forged $S --security-dir "$w/bundle-forged" \
  --pub rehab/prescription@device/dev-1 --duration $T
wait
pids=()
[[ "$(max_matched dev1 sub rehab/prescription)" == 1 ]] && ok "the legitimate dev-1 matched the clinic's writer" ||
  fail "the legitimate dev-1 never matched the clinic's writer: $(tail -c 300 "$w/dev1.log")"
[[ "$(max_matched clinic pub rehab/prescription)" == 1 ]] && ok "the clinic's writer matched only the legitimate dev-1" ||
  fail "the clinic's writer matched $(max_matched clinic pub rehab/prescription) readers (expected 1)"
[[ "$(max_matched forged pub rehab/prescription)" == 0 ]] &&
  ok "the participant with foreign-signed permissions matched nothing of ours" ||
  fail "the participant with foreign-signed permissions matched $(max_matched forged pub rehab/prescription) readers (expected 0)"

if ((failures > 0)); then
  echo "$failures check(s) failed"
  exit 1
fi
echo "all checks passed"
