#!/usr/bin/env bash
# Makes, locally, the base images that docker/*.Dockerfile name, for machines with
# no container registry (on a machine that reaches Docker Hub there is nothing to
# do: `docker build` pulls the real images).
#
#   bash docker/base-images.sh [--rust]
#
# - debian:bookworm-slim: a Debian 12 minbase root file system from `debootstrap`
#   (Debian's package mirror), trimmed the way the official slim image is (no
#   docs, man pages, locales or apt lists), imported with `docker import`.
# - rust:<X.Y>-slim-bookworm (with --rust): that image plus gcc, libc6-dev and
#   ca-certificates (what the official rust:*-slim image adds) and this machine's
#   Rust toolchain (rustup's active one: cargo, rustc, the x86_64 std), laid out as
#   the official image lays it out (RUSTUP_HOME=/usr/local/rustup,
#   CARGO_HOME=/usr/local/cargo, cargo and rustc on PATH). X.Y must be the host's
#   rustc version; the tag is printed on stdout.
#
# Idempotent: an image that exists is kept. The Debian root file system is cached
# as a tarball in $QUAD_DOCKER_CACHE (default /var/tmp/quadrotor-docker), so a
# machine whose engine starts empty re-imports it in a second instead of
# re-running debootstrap (about 40 s). Needs root (debootstrap), and installs
# debootstrap with apt-get when it is missing.
set -euo pipefail

CACHE="${QUAD_DOCKER_CACHE:-/var/tmp/quadrotor-docker}"
MIRROR="${DEBIAN_MIRROR:-http://deb.debian.org/debian}"
DEBIAN_TAG="debian:bookworm-slim"
want_rust=0
[[ "${1:-}" == "--rust" ]] && want_rust=1

log() { echo "base-images.sh: $*" >&2; }
die() {
    log "$*"
    exit 1
}
have_image() { docker image inspect "$1" >/dev/null 2>&1; }

mkdir -p "$CACHE"

# --- debian:bookworm-slim ---------------------------------------------------------
if have_image "$DEBIAN_TAG"; then
    log "$DEBIAN_TAG exists"
else
    tarball="$CACHE/bookworm-minbase.tar"
    if [[ ! -s "$tarball" ]]; then
        if ! command -v debootstrap >/dev/null 2>&1; then
            log "installing debootstrap"
            { apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq debootstrap; } >&2 ||
                die "cannot install debootstrap"
        fi
        rootfs="$CACHE/rootfs.tmp"
        rm -rf "$rootfs"
        log "debootstrap --variant=minbase bookworm from $MIRROR"
        debootstrap --variant=minbase bookworm "$rootfs" "$MIRROR" >"$CACHE/debootstrap.log" 2>&1 ||
            {
                tail -n 30 "$CACHE/debootstrap.log" >&2
                die "debootstrap failed (log: $CACHE/debootstrap.log)"
            }
        # Trim as the official slim image does; apt sources as the official image has them.
        rm -rf "$rootfs"/var/cache/apt/archives/*.deb "$rootfs"/var/cache/apt/*.bin \
            "$rootfs"/var/lib/apt/lists/* "$rootfs"/usr/share/doc/* "$rootfs"/usr/share/man/* \
            "$rootfs"/usr/share/info/* "$rootfs"/usr/share/locale/* "$rootfs"/var/log/*.log \
            "$rootfs"/tmp/* "$rootfs"/etc/apt/sources.list
        cat >"$rootfs/etc/apt/sources.list.d/debian.sources" <<EOF
Types: deb
URIs: $MIRROR
Suites: bookworm bookworm-updates
Components: main
Signed-By: /usr/share/keyrings/debian-archive-keyring.gpg

Types: deb
URIs: ${MIRROR%/debian}/debian-security
Suites: bookworm-security
Components: main
Signed-By: /usr/share/keyrings/debian-archive-keyring.gpg
EOF
        # Keep later apt-get installs slim, as the official image does.
        cat >"$rootfs/etc/dpkg/dpkg.cfg.d/docker-slim" <<'EOF'
path-exclude /usr/share/doc/*
path-include /usr/share/doc/*/copyright
path-exclude /usr/share/man/*
path-exclude /usr/share/info/*
path-exclude /usr/share/locale/*
EOF
        echo 'APT::Install-Recommends "false";' >"$rootfs/etc/apt/apt.conf.d/docker-no-recommends"
        tar -C "$rootfs" --numeric-owner -cf "$tarball.tmp" .
        mv "$tarball.tmp" "$tarball"
        rm -rf "$rootfs"
    fi
    log "importing $DEBIAN_TAG from $tarball"
    docker import --change 'CMD ["bash"]' --change 'ENV PATH=/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin' \
        "$tarball" "$DEBIAN_TAG" >/dev/null
fi

# --- rust:<X.Y>-slim-bookworm -----------------------------------------------------
if [[ "$want_rust" == 1 ]]; then
    rustc_version="$(rustc --version | awk '{print $2}')" # e.g. 1.95.0
    [[ "$rustc_version" =~ ^[0-9]+\.[0-9]+\.[0-9]+$ ]] || die "cannot read the host's rustc version ($rustc_version)"
    rust_tag="rust:${rustc_version%.*}-slim-bookworm"
    if have_image "$rust_tag"; then
        log "$rust_tag exists"
    else
        sysroot="$(rustc --print sysroot)"
        host_triple="$(rustc -vV | awk '/^host:/ {print $2}')"
        [[ "$host_triple" == "x86_64-unknown-linux-gnu" ]] || die "host toolchain is $host_triple; expected x86_64-unknown-linux-gnu"
        context="$CACHE/rust-context"
        rm -rf "$context"
        tc="$context/toolchain"
        mkdir -p "$tc/bin" "$tc/lib/rustlib/$host_triple"
        # Hard links where the file systems allow (no copy), else a copy.
        link() { cp -al "$@" 2>/dev/null || cp -a "$@"; }
        link "$sysroot/bin/cargo" "$sysroot/bin/rustc" "$sysroot/bin/rustdoc" "$tc/bin/"
        link "$sysroot"/lib/*.so* "$tc/lib/"
        link "$sysroot/lib/rustlib/$host_triple/lib" "$sysroot/lib/rustlib/$host_triple/bin" \
            "$tc/lib/rustlib/$host_triple/"
        [[ -d "$sysroot/lib/rustlib/etc" ]] && link "$sysroot/lib/rustlib/etc" "$tc/lib/rustlib/"
        cat >"$context/Dockerfile" <<EOF
FROM $DEBIAN_TAG
RUN apt-get update \\
    && apt-get install -y --no-install-recommends ca-certificates gcc libc6-dev \\
    && rm -rf /var/lib/apt/lists/*
ENV RUSTUP_HOME=/usr/local/rustup \\
    CARGO_HOME=/usr/local/cargo \\
    PATH=/usr/local/cargo/bin:/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin \\
    RUST_VERSION=$rustc_version
COPY toolchain /usr/local/rustup/toolchains/$rustc_version-$host_triple
RUN mkdir -p /usr/local/cargo/bin \\
    && for t in cargo rustc rustdoc; do ln -s /usr/local/rustup/toolchains/$rustc_version-$host_triple/bin/\$t /usr/local/cargo/bin/\$t; done \\
    && cargo --version && rustc --version
EOF
        log "building $rust_tag from $DEBIAN_TAG and the host's Rust $rustc_version"
        DOCKER_BUILDKIT=0 docker build -q -t "$rust_tag" "$context" >/dev/null ||
            die "building $rust_tag failed"
        rm -rf "$context"
    fi
    echo "$rust_tag"
fi
