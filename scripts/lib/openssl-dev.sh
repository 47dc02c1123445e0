# shellcheck shell=bash
# Sourced (not run) by scripts/test-all.sh, scripts/patch-suite.sh and tests/harness/run.sh.
#
#   ensure_openssl_dev
#
# OpenSSL's development files, which the `security` feature builds against
# (on Debian: libssl-dev and pkg-config). Installs them with apt-get when they
# are missing and this runs as root; otherwise says what to install and
# returns non-zero.
ensure_openssl_dev() {
  local me="${0##*/}"
  have() { command -v pkg-config >/dev/null 2>&1 && pkg-config --exists openssl; }
  if have; then return 0; fi
  if [[ "$(id -u)" == 0 ]] && command -v apt-get >/dev/null 2>&1; then
    echo "$me: installing libssl-dev and pkg-config (the security feature builds against OpenSSL)" >&2
    DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends libssl-dev pkg-config >&2 ||
      { apt-get update >&2 && DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends libssl-dev pkg-config >&2; }
  fi
  have || {
    echo "$me: OpenSSL's development files not found (pkg-config openssl): on Debian," \
      "apt-get install libssl-dev pkg-config" >&2
    return 1
  }
}
