#!/usr/bin/env bash
# Builds tests/interop/cyclone/clock_peer against the system's Cyclone DDS
# (Debian 12: cyclonedds-dev for the headers and libddsc, cyclonedds-tools for
# idlc, libddsc0debian for the DDS Security plugins) into OUT_DIR, and prints
# the binary's path. Installs those packages, gcc and libc6-dev with apt-get
# when run as root and one is missing (checked on a bare debian:bookworm-slim);
# otherwise says what to install.
#
#   tests/interop/cyclone/build.sh OUT_DIR
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
out="${1:?usage: build.sh OUT_DIR}"
packages=(cyclonedds-dev cyclonedds-tools libddsc0debian gcc libc6-dev)
plugins="/usr/lib/x86_64-linux-gnu/libddsc0debian"
if ! command -v idlc >/dev/null 2>&1 || ! command -v gcc >/dev/null 2>&1 \
  || [[ ! -f /usr/include/stdio.h ]] || [[ ! -f /usr/include/dds/dds.h ]] \
  || [[ ! -f "$plugins/libdds_security_auth.so" ]]; then
  if [[ "$(id -u)" == 0 ]] && command -v apt-get >/dev/null 2>&1; then
    echo "build.sh: installing ${packages[*]}" >&2
    DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends "${packages[@]}" >&2 \
      || { apt-get update >&2 && DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends "${packages[@]}" >&2; }
  else
    echo "build.sh: Cyclone DDS with its security plugins is missing (on Debian 12: apt-get install ${packages[*]})" >&2
    exit 1
  fi
fi
mkdir -p "$out"
(cd "$out" && idlc "$here/ros_types.idl" 2>/dev/null)
gcc -O1 -Wall -Wextra -o "$out/clock_peer" -I"$out" "$here/clock_peer.c" "$out/ros_types.c" -lddsc >&2
echo "$out/clock_peer"
