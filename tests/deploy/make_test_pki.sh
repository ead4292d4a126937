#!/usr/bin/env bash
# make_test_pki.sh OUT: the deployment tests' PKI, generated at test time into
# the build tree with deploy/security/rehab-pki (never committed).
#   OUT/main     the clinic PKI: clinic recorder calibrate discovery device-dev-1 device-dev-2
#                display-dev-1
#                device-dev-3 (permissions expired, certificate valid)
#                device-dev-4 (permissions not yet valid)
#                device-dev-5 (certificate expired, permissions valid)
#                device-dev-6 (revoked: every bundle's identity_ca.pem carries the CRL)
#   OUT/foreign  another CA pair issuing the same subject names
#   OUT/bad/tampered-permissions  device-dev-1 whose signed permissions were edited
#                                 to name device/dev-2 (one byte)
#   OUT/bad/tampered-governance   device-dev-1 whose signed governance was edited
#                                 (rtps protection ENCRYPT -> NONE)
#   OUT/bad/forged-permissions    device-dev-1's real key and certificate with
#                                 clinic-like permissions signed by the foreign
#                                 permissions CA (a stolen device key plus self-made rights)
#   OUT/bad/stolen-dev-6          device-dev-6's bundle as issued, before its revocation
#                                 (what a thief of the home's files holds)
#   OUT/bad/clinic-before-revocation  the clinic's bundle before dev-6 was revoked (a
#                                 host that never got the new CRL: the tests' control)
#   OUT/lapsed   a copy of OUT/main whose CRL is past its nextUpdate
set -euo pipefail
out=${1:?usage: make_test_pki.sh OUT}
here=$(cd "$(dirname "$0")" && pwd)
pki="$here/../../deploy/security/rehab-pki"
rm -rf "$out"
mkdir -p "$out/bad"
m="$out/main" f="$out/foreign"
"$pki" init --pki "$m" >/dev/null
"$pki" governance --pki "$m" >/dev/null
for r in clinic recorder calibrate discovery bridge; do "$pki" identity --pki "$m" --role $r >/dev/null; done
"$pki" identity --pki "$m" --role device --device-id dev-1 >/dev/null
"$pki" identity --pki "$m" --role device --device-id dev-2 >/dev/null
"$pki" identity --pki "$m" --role device --device-id dev-3 --not-before "now - 10 days" --not-after "now - 1 day" --cert-days 30 >/dev/null
"$pki" identity --pki "$m" --role device --device-id dev-4 --not-before "now + 2 days" --not-after "now + 30 days" >/dev/null
"$pki" identity --pki "$m" --role device --device-id dev-5 --cert-not-after "now - 1 day" >/dev/null
"$pki" identity --pki "$m" --role display --device-id dev-1 >/dev/null
"$pki" identity --pki "$m" --role device --device-id dev-6 >/dev/null
cp -r "$m/identities/device-dev-6" "$out/bad/stolen-dev-6"
cp -r "$m/identities/clinic" "$out/bad/clinic-before-revocation"
"$pki" revoke --pki "$m" device-dev-6 >/dev/null
"$pki" verify --pki "$m" device-dev-6 >/dev/null 2>&1 && { echo "make_test_pki: device-dev-6 still verifies after its revocation" >&2; exit 1; }
cp -r "$m" "$out/lapsed"
"$pki" crl --pki "$out/lapsed" --renew --crl-next-update "now - 1 hour" >/dev/null 2>&1 || true
openssl crl -in "$out/lapsed/ca/identity_ca.crl.pem" -noout -nextupdate >/dev/null
"$pki" init --pki "$f" --org "RehabLink Clinic" >/dev/null
"$pki" governance --pki "$f" >/dev/null
"$pki" identity --pki "$f" --role clinic >/dev/null
"$pki" identity --pki "$f" --role device --device-id dev-1 >/dev/null

d1="$m/identities/device-dev-1"
t="$out/bad/tampered-permissions"
cp -r "$d1" "$t"
sed -i 's#<partition>device/dev-1</partition>#<partition>device/dev-2</partition>#' "$t/permissions.p7s"
grep -q 'device/dev-2' "$t/permissions.p7s"
t="$out/bad/tampered-governance"
cp -r "$d1" "$t"
sed -i 's#<rtps_protection_kind>ENCRYPT#<rtps_protection_kind>NONE#' "$t/governance.p7s"
grep -q '<rtps_protection_kind>NONE' "$t/governance.p7s"
t="$out/bad/forged-permissions"
cp -r "$d1" "$t"
sed -e 's#CN=clinic,OU=clinic#CN=device-dev-1,OU=device#' "$f/identities/clinic/permissions.xml" >"$t/permissions.xml"
"$pki" sign --pki "$f" "$t/permissions.xml" "$t/permissions.p7s"
cp "$f/identities/clinic/permissions_ca.pem" "$f/identities/clinic/governance.p7s" "$t/"
echo "make_test_pki: $out"
