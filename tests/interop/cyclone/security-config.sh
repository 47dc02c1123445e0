#!/usr/bin/env bash
# Prints Cyclone DDS's configuration for DDS Security with one enclave of an
# SROS2 keystore (scripts/sros2-keystore.sh, or `ros2 security`), with the
# plugins of Debian 12's libddsc0debian. Use it as CYCLONEDDS_URI:
#
#   tests/interop/cyclone/security-config.sh KEYSTORE/enclaves/operator > cyclone.xml
#   CYCLONEDDS_URI=file://$PWD/cyclone.xml clock_peer read-clock 120 6
#
# Options (before the enclave):
#   --trace FILE   also trace Cyclone DDS at its finest verbosity into FILE
set -euo pipefail
usage() { echo "usage: security-config.sh [--trace FILE] ENCLAVE_DIR" >&2; exit 2; }
trace=""
if [[ "${1:-}" == "--trace" ]]; then
  [[ $# -ge 2 ]] || usage
  trace="$2"
  shift 2
fi
[[ $# -eq 1 ]] || usage
enclave="$(cd "$1" 2>/dev/null && pwd)" || { echo "security-config.sh: no enclave directory $1" >&2; exit 1; }
for file in identity_ca.cert.pem cert.pem key.pem permissions_ca.cert.pem governance.p7s permissions.p7s; do
  [[ -r "$enclave/$file" ]] || { echo "security-config.sh: $enclave/$file is missing or unreadable" >&2; exit 1; }
done
plugins="${CYCLONE_SECURITY_PLUGINS:-/usr/lib/x86_64-linux-gnu/libddsc0debian}"
tracing=""
if [[ -n "$trace" ]]; then
  tracing="<Tracing><Verbosity>finest</Verbosity><OutputFile>$trace</OutputFile></Tracing>"
fi
cat <<XML
<CycloneDDS xmlns="https://cdds.io/config"><Domain id="any">$tracing<Security>
  <Authentication>
    <Library path="$plugins/libdds_security_auth.so" initFunction="init_authentication" finalizeFunction="finalize_authentication"/>
    <IdentityCA>file:$enclave/identity_ca.cert.pem</IdentityCA><IdentityCertificate>file:$enclave/cert.pem</IdentityCertificate><PrivateKey>file:$enclave/key.pem</PrivateKey>
  </Authentication>
  <AccessControl>
    <Library path="$plugins/libdds_security_ac.so" initFunction="init_access_control" finalizeFunction="finalize_access_control"/>
    <PermissionsCA>file:$enclave/permissions_ca.cert.pem</PermissionsCA><Governance>file:$enclave/governance.p7s</Governance><Permissions>file:$enclave/permissions.p7s</Permissions>
  </AccessControl>
  <Cryptographic>
    <Library path="$plugins/libdds_security_crypto.so" initFunction="init_crypto" finalizeFunction="finalize_crypto"/>
  </Cryptographic>
</Security></Domain></CycloneDDS>
XML
