#!/usr/bin/env bash
# Certificate revocation on a secure domain (docs/deployment.md section 2),
# inside a private network namespace, with the CRL rehab-pki appends to
# every bundle's identity_ca.pem. Each refusal runs beside a positive control.
source "$(dirname "$0")/lib.sh"
S="--profile rehab_local_secure"
PKI_TOOL="$(dirname "$0")/../../deploy/security/rehab-pki"

echo "# 1. a revoked home device no longer matches the clinic"
T=7
bg rc1 $S --security-dir $M/clinic --pub rehab/prescription@device/dev-1 --duration $T
bg rc6 $S --security-dir $M/clinic --pub rehab/prescription@device/dev-6 --id dev-6 --duration $T
bg oc6 $S --security-dir $BAD/clinic-before-revocation --pub rehab/prescription@device/dev-6 --id dev-6 --duration $T
bg d1 $S --security-dir $M/device-dev-1 --sub rehab/prescription@device/dev-1 --duration $T
bg stolen $S --security-dir $BAD/stolen-dev-6 --sub rehab/prescription@device/dev-6 --pub rehab/device_state@device/dev-6 --id dev-6 --duration $T
bg rstate $S --security-dir $M/clinic --sub 'rehab/device_state@device/*' --duration $T
wait
expect_gt "dev-1 (not revoked) receives the clinic's prescriptions" "$(summary_count d1 sub:rehab/prescription)" 20
expect_eq "the clinic's writer for dev-1 matched dev-1" "$(max_matched rc1 pub rehab/prescription)" 1
expect_eq "the clinic (with the CRL) never matches revoked dev-6" "$(max_matched rc6 pub rehab/prescription)" 0
expect_eq "the clinic's state reader matches nothing of revoked dev-6" "$(max_matched rstate sub rehab/device_state)" 0
expect_eq "control: a clinic without the new CRL still matches the stolen dev-6 bundle" "$(max_matched oc6 pub rehab/prescription)" 1
expect_eq "the stolen dev-6 bundle matched only that control clinic" "$(max_matched stolen sub rehab/prescription)" 1

echo "# 2. a revoked certificate or a lapsed CRL refuses the participant itself"
refused_identity() {  # refused_identity WHAT DIR PATTERN
  local out rc=0
  out=$("$PROBE" $S --security-dir "$2" --duration 0.1 2>&1) || rc=$?
  if [[ $rc -eq 3 && "$out" == *"DDS-Security refused this identity"*"$3"* ]]; then ok "$1: refused"
  else fail "$1: expected the participant to be refused with '$3' (exit 3), got exit $rc: $(tail -c 400 <<<"$out")"; fi
}
allowed_identity() {
  local out rc=0
  out=$("$PROBE" $S --security-dir "$2" --duration 0.1 2>&1) || rc=$?
  if [[ $rc -eq 0 ]]; then ok "$1: allowed"; else fail "$1: expected success, got exit $rc: $(tail -c 300 <<<"$out")"; fi
}
allowed_identity "dev-1 with the current CRL" $M/device-dev-1
refused_identity "dev-6 with the CRL that revokes it" $M/device-dev-6 "this certificate is revoked"
refused_identity "the clinic with a lapsed CRL" $PKI/lapsed/identities/clinic "lapsed at"
refused_identity "dev-1 with a lapsed CRL" $PKI/lapsed/identities/device-dev-1 "lapsed at"

echo "# 3. a CRL that lapses while the clinic runs"
# A copy of the PKI whose CRL lapses 12 s from now (rehab-pki warns: exit 2).
short=$LOGS/short-pki
cp -r "$PKI/main" "$short"
rc=0
"$PKI_TOOL" crl --pki "$short" --renew --crl-next-update "now + 12 seconds" >"$LOGS/short-crl.log" 2>&1 || rc=$?
expect_eq "rehab-pki crl warns about the CRL about to lapse (exit 2)" "$rc" 2
rc=0
"$PKI_TOOL" verify --pki "$short" clinic >"$LOGS/short-verify.log" 2>&1 || rc=$?
expect_eq "rehab-pki verify warns about it too (exit 2)" "$rc" 2
lapse=$(( $(date +%s) + 12 ))
bg sclinic $S --security-dir "$short/identities/clinic" --pub rehab/prescription@device/dev-1 --duration 26
bg nclinic $S --security-dir $M/clinic --pub rehab/prescription@device/dev-2 --id dev-2 --duration 26
bg early $S --security-dir $M/device-dev-1 --sub rehab/prescription@device/dev-1 --duration 22
while (( $(date +%s) <= lapse + 1 )); do sleep 0.5; done
bg late1 $S --security-dir $M/device-dev-1 --sub rehab/prescription@device/dev-1 --duration 8
bg late2 $S --security-dir $M/device-dev-2 --sub rehab/prescription@device/dev-2 --duration 8
wait
expect_eq "before the lapse the clinic matched dev-1" "$(max_matched early sub rehab/prescription)" 1
# 20 Hz for about 20 s: an authenticated peer is not cut off by the lapse.
expect_gt "dev-1, authenticated before the lapse, keeps receiving after it" "$(summary_count early sub:rehab/prescription)" 300
expect_eq "after the lapse the running clinic refuses a (re)connecting dev-1" "$(max_matched late1 sub rehab/prescription)" 0
expect_eq "control: a clinic with a current CRL accepts dev-2 at the same time" "$(max_matched late2 sub rehab/prescription)" 1
finish
