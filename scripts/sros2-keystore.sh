#!/usr/bin/env bash
# An SROS2 keystore for the node pair, made with the system's openssl (no ROS
# installation needed), in the layout of `ros2 security create_keystore` and
# `ros2 security create_enclave`:
#
#   KEYSTORE/public/ca.cert.pem          one CA for identities and permissions (as
#   KEYSTORE/private/ca.key.pem          sros2), identity_ca.* and permissions_ca.*
#                                        link to it
#   KEYSTORE/enclaves/governance.xml|.p7s  encrypted discovery, liveliness and data
#   KEYSTORE/enclaves/NAME/              cert.pem, key.pem, identity_ca.cert.pem,
#                                        permissions_ca.cert.pem, governance.p7s,
#                                        permissions.xml, permissions.p7s
#
# Each enclave's permissions grant exactly the topics and services its node uses
# (its role): the plant may read `command`, and only the controller's enclave
# may write it.
#
# Usage:
#   scripts/sros2-keystore.sh create KEYSTORE [--days N] [--domains MIN-MAX] [--protection full|discovery]
#       the CA, the governance and the enclaves /plant /controller /reference
#       /recorder /operator. --protection full (the default): discovery,
#       liveliness and data encrypted, RTPS messages signed; discovery: only
#       discovery and liveliness encrypted, data and messages in the clear
#       (authentication and access control as with full). Both fly the trio
#       with the patched rustdds 0.15.1 (docs/security.md). --domains: the
#       domain ids the governance and permissions cover (default 0-230, as
#       sros2; Cyclone DDS refuses a governance with ids above 230).
#   scripts/sros2-keystore.sh enclave KEYSTORE /NAME ROLE [--namespace /NS] [--days N]
#       one more enclave; ROLE: plant, controller, reference, recorder, operator
#       (--namespace: the role's relative topics under /NS, e.g. /uav1)
#   scripts/sros2-keystore.sh ca KEYSTORE_DIR
#       only a CA (for a test of a certificate from another CA)
# Environment: SROS2_NOT_BEFORE / SROS2_NOT_AFTER (openssl dates, YYYYMMDDHHMMSSZ)
# override the enclave certificate's validity (for a test of an expired one).
set -euo pipefail

die() { echo "sros2-keystore.sh: $*" >&2; exit 2; }
command -v openssl >/dev/null 2>&1 || die "openssl not found (on Debian: apt-get install openssl)"

days=3650
# sros2's range. Cyclone DDS refuses a governance with a domain above 230
# ("Can not parse governance file"); the PyPI Fast DDS has no security.
domains="0-230"
protection=full

make_ca() {
  local ks="$1"
  mkdir -p "$ks/public" "$ks/private"
  if [[ -f "$ks/private/ca.key.pem" ]]; then return; fi
  openssl genpkey -algorithm EC -pkeyopt ec_paramgen_curve:prime256v1 -out "$ks/private/ca.key.pem" 2>/dev/null
  openssl req -new -x509 -sha256 -days "$days" -key "$ks/private/ca.key.pem" \
    -subj "/CN=quadrotor keystore CA" -out "$ks/public/ca.cert.pem" \
    -addext "basicConstraints=critical,CA:TRUE" 2>/dev/null
  for kind in identity_ca permissions_ca; do
    ln -sf ca.cert.pem "$ks/public/$kind.cert.pem"
    ln -sf ca.key.pem "$ks/private/$kind.key.pem"
  done
  chmod 600 "$ks/private/ca.key.pem"
}

# S/MIME, clear-signed (detached), as sros2 and Fast DDS write them.
sign() {
  local ks="$1" in="$2" out="$3"
  openssl smime -sign -text -in "$in" -out "$out" \
    -signer "$ks/public/ca.cert.pem" -inkey "$ks/private/ca.key.pem" 2>/dev/null
}

domain_range() {
  local min="${domains%-*}" max="${domains#*-}"
  printf '<domains><id_range><min>%s</min><max>%s</max></id_range></domains>' "$min" "$max"
}

make_governance() {
  local ks="$1"
  local rtps=SIGN data=ENCRYPT
  case "$protection" in
    full) ;;
    discovery) rtps=NONE data=NONE ;;
    *) die "--protection $protection: full or discovery" ;;
  esac
  mkdir -p "$ks/enclaves"
  cat >"$ks/enclaves/governance.xml" <<XML
<?xml version="1.0" encoding="UTF-8"?>
<dds xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://www.omg.org/spec/DDS-SECURITY/20170901/omg_shared_ca_governance.xsd">
  <domain_access_rules>
    <domain_rule>
      $(domain_range)
      <allow_unauthenticated_participants>false</allow_unauthenticated_participants>
      <enable_join_access_control>true</enable_join_access_control>
      <discovery_protection_kind>ENCRYPT</discovery_protection_kind>
      <liveliness_protection_kind>ENCRYPT</liveliness_protection_kind>
      <rtps_protection_kind>${rtps}</rtps_protection_kind>
      <topic_access_rules>
        <topic_rule>
          <topic_expression>*</topic_expression>
          <enable_discovery_protection>true</enable_discovery_protection>
          <enable_liveliness_protection>true</enable_liveliness_protection>
          <enable_read_access_control>true</enable_read_access_control>
          <enable_write_access_control>true</enable_write_access_control>
          <metadata_protection_kind>${data}</metadata_protection_kind>
          <data_protection_kind>${data}</data_protection_kind>
        </topic_rule>
      </topic_access_rules>
    </domain_rule>
  </domain_access_rules>
</dds>
XML
  sign "$ks" "$ks/enclaves/governance.xml" "$ks/enclaves/governance.p7s"
}

# The DDS topic names a role publishes and subscribes (ROS: rt/ topics, rq/ and
# rr/ services), given its namespace prefix `ns` (empty, or `uav1/`) and its
# node's fully qualified name for its own parameter services.
role_topics() {
  local role="$1" ns="$2" node="$3"
  local common_pub="rt/rosout rt/parameter_events ros_discovery_info rr/${node}/*"
  # rt/clock: every node (ros2-client subscribes it for use_sim_time).
  local common_sub="ros_discovery_info rt/parameter_events rt/clock rq/${node}/*"
  case "$role" in
    plant)
      pub="rt/${ns}odom rt/clock rt/tf rt/tf_static rt/${ns}flown_path rt/${ns}reference_path rt/${ns}markers rt/${ns}scenario"
      sub="rt/${ns}command rt/${ns}reference" ;;
    controller)
      pub="rt/${ns}command rt/${ns}status"
      sub="rt/${ns}odom rt/${ns}reference rt/${ns}setpoint" ;;
    reference)
      pub="rt/${ns}reference"
      sub="rt/clock" ;;
    recorder)
      pub=""
      sub="rt/*" ;;
    operator)
      pub="rt/${ns}setpoint rq/*"
      sub="rt/* rr/*" ;;
    *) die "unknown role $role (plant, controller, reference, recorder, operator)" ;;
  esac
  pub="$common_pub $pub"
  sub="$common_sub $sub"
}

topics_xml() {
  local t
  printf '<topics>'
  for t in $1; do printf '<topic>%s</topic>' "$t"; done
  printf '</topics>'
}

make_enclave() {
  local ks="$1" name="$2" role="$3" namespace="${4:-}"
  [[ "$name" =~ ^(/[A-Za-z0-9_]+)+$ ]] || die "enclave name $name: an absolute path of letters, digits and _ (/plant)"
  [[ -f "$ks/private/ca.key.pem" && -f "$ks/enclaves/governance.p7s" ]] || die "$ks is not a keystore (run create first)"
  local dir="$ks/enclaves${name}"
  local ns=""
  if [[ -n "$namespace" ]]; then
    [[ "$namespace" =~ ^(/[A-Za-z0-9_]+)+$ ]] || die "namespace $namespace: an absolute name (/uav1)"
    ns="${namespace#/}/"
  fi
  # The node's own parameter services: NS/NODE, NODE the enclave's last part.
  local node="${ns}${name##*/}"
  mkdir -p "$dir"
  openssl genpkey -algorithm EC -pkeyopt ec_paramgen_curve:prime256v1 -out "$dir/key.pem" 2>/dev/null
  chmod 600 "$dir/key.pem"
  # The subject is CN=/plant, as sros2 writes it; -subj needs its slashes escaped.
  openssl req -new -sha256 -key "$dir/key.pem" -subj "/CN=${name//\//\\/}" -out "$dir/cert.csr" 2>/dev/null
  if [[ -n "${SROS2_NOT_BEFORE:-}" || -n "${SROS2_NOT_AFTER:-}" ]]; then
    # `openssl x509 -req` has no start date; `openssl ca` has, with its own config.
    local cadir; cadir="$(mktemp -d)"
    touch "$cadir/index.txt"; echo 01 >"$cadir/serial"
    cat >"$cadir/ca.cnf" <<CNF
[ ca ]
default_ca = quad
[ quad ]
database = $cadir/index.txt
serial = $cadir/serial
new_certs_dir = $cadir
default_md = sha256
policy = any
unique_subject = no
[ any ]
commonName = supplied
CNF
    openssl ca -batch -config "$cadir/ca.cnf" -cert "$ks/public/ca.cert.pem" -keyfile "$ks/private/ca.key.pem" \
      -in "$dir/cert.csr" -out "$dir/cert.pem" -notext \
      -startdate "${SROS2_NOT_BEFORE:-20200101000000Z}" -enddate "${SROS2_NOT_AFTER:-20991231000000Z}" 2>/dev/null
    rm -rf "$cadir"
  else
    openssl x509 -req -sha256 -days "$days" -in "$dir/cert.csr" -CA "$ks/public/ca.cert.pem" \
      -CAkey "$ks/private/ca.key.pem" -CAcreateserial -out "$dir/cert.pem" 2>/dev/null
  fi
  rm -f "$dir/cert.csr" "$ks/public/ca.cert.srl"
  local up; up="$(python3 -c 'import os,sys; print(os.path.relpath(sys.argv[1], sys.argv[2]))' "$ks" "$dir")"
  ln -sf "$up/public/identity_ca.cert.pem" "$dir/identity_ca.cert.pem"
  ln -sf "$up/public/permissions_ca.cert.pem" "$dir/permissions_ca.cert.pem"
  ln -sf "$up/enclaves/governance.p7s" "$dir/governance.p7s"
  role_topics "$role" "$ns" "$node"
  local not_before not_after
  not_before="$(date -u +%Y-%m-%dT%H:%M:%S)"
  not_after="$(date -u -d "+${days} days" +%Y-%m-%dT%H:%M:%S)"
  local publish="" subscribe=""
  [[ -n "${pub// /}" ]] && publish="<publish>$(topics_xml "$pub")</publish>"
  [[ -n "${sub// /}" ]] && subscribe="<subscribe>$(topics_xml "$sub")</subscribe>"
  cat >"$dir/permissions.xml" <<XML
<?xml version="1.0" encoding="UTF-8"?>
<dds xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://www.omg.org/spec/DDS-SECURITY/20170901/omg_shared_ca_permissions.xsd">
  <permissions>
    <grant name="${name}">
      <subject_name>CN=${name}</subject_name>
      <validity><not_before>${not_before}</not_before><not_after>${not_after}</not_after></validity>
      <allow_rule>
        $(domain_range)
        ${publish}
        ${subscribe}
      </allow_rule>
      <default>DENY</default>
    </grant>
  </permissions>
</dds>
XML
  sign "$ks" "$dir/permissions.xml" "$dir/permissions.p7s"
  echo "enclave $name ($role) in $dir"
}

cmd="${1:-}"; shift || true
case "$cmd" in
  create)
    ks="${1:?usage: create KEYSTORE}"; shift
    while [[ $# -gt 0 ]]; do
      case "$1" in
        --days) days="$2"; shift 2 ;;
        --domains)
          if ! { [[ "${2:-}" =~ ^([0-9]+)-([0-9]+)$ ]] &&
                 (( BASH_REMATCH[1] <= BASH_REMATCH[2] && BASH_REMATCH[2] <= 232 )); }; then
            die "--domains ${2:-}: MIN-MAX, 0 <= MIN <= MAX <= 232 (e.g. 0-230)"
          fi
          domains="$2"; shift 2 ;;
        --protection)
          [[ "${2:-}" == full || "${2:-}" == discovery ]] || die "--protection ${2:-}: full or discovery"
          protection="$2"; shift 2 ;;
        *) die "unknown argument $1" ;;
      esac
    done
    make_ca "$ks"
    make_governance "$ks"
    for role in plant controller reference recorder operator; do
      make_enclave "$ks" "/$role" "$role"
    done
    echo "keystore $ks: export ROS_SECURITY_KEYSTORE=$ks ROS_SECURITY_ENABLE=true ROS_SECURITY_STRATEGY=Enforce"
    ;;
  enclave)
    ks="${1:?usage: enclave KEYSTORE /NAME ROLE}"; name="${2:?enclave name}"; role="${3:?role}"; shift 3
    namespace=""
    while [[ $# -gt 0 ]]; do
      case "$1" in
        --namespace) namespace="$2"; shift 2 ;;
        --days) days="$2"; shift 2 ;;
        *) die "unknown argument $1" ;;
      esac
    done
    make_enclave "$ks" "$name" "$role" "$namespace"
    ;;
  ca)
    make_ca "${1:?usage: ca DIR}"
    ;;
  -h|--help|"") sed -n '2,32p' "$0" ;;
  *) die "unknown command $cmd (create, enclave, ca; --help)" ;;
esac
