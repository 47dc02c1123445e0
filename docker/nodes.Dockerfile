# The three ROS 2 nodes (plant, controller, reference) in one image.
#
#   docker build -f docker/nodes.Dockerfile -t quadrotor-nodes .     (from the repository root)
#
# Stage 1 builds the release binaries on the official Rust image; stage 2 is a
# slim Debian with only the binaries and config/. The binaries need nothing but
# glibc, libgcc_s and OpenSSL's libssl3 (ros2-client + rustdds are pure Rust: no
# ROS installation; DDS Security, compiled in and off unless ROS_SECURITY_ENABLE
# says otherwise, links the system's OpenSSL: libssl-dev in the build stage,
# libssl3 in the image, both from Debian's mirror).
#
# Offline builds (what docker/run.sh does on machines with no container
# registry and no crates.io inside `docker build`): put `cargo vendor` output in
# docker/offline/cargo/vendor and the build uses it instead of crates.io; or put
# ready binaries in docker/offline/cargo/bin and the build only copies them
# (docker/run.sh --prebuilt). Both folders are filled at build time, never committed.

ARG BUILD_IMAGE=rust:1.95-slim-bookworm
ARG RUNTIME_IMAGE=debian:bookworm-slim

FROM ${BUILD_IMAGE} AS build
WORKDIR /src
COPY Cargo.toml Cargo.lock ./
COPY crates crates
# quad-msgs embeds msgs/quadrotor_msgs/msg/*.msg (the schemas of its MCAP recordings).
COPY msgs msgs
# The upstream fixes carried with [patch.crates-io] (patches/*/README.md).
COPY patches patches
COPY docker/offline/cargo docker/offline/cargo
# Release build without debug info (the workspace profile keeps line tables,
# which only make the image larger).
ENV CARGO_PROFILE_RELEASE_DEBUG=false \
    CARGO_PROFILE_RELEASE_STRIP=debuginfo
RUN set -eu; \
    if [ -d docker/offline/cargo/vendor ]; then \
        echo "using the vendored crates of docker/offline/cargo/vendor"; \
        mkdir -p .cargo; \
        printf '[source.crates-io]\nreplace-with = "vendored"\n[source.vendored]\ndirectory = "%s"\n[net]\noffline = true\n' \
            "$PWD/docker/offline/cargo/vendor" > .cargo/config.toml; \
    fi; \
    if [ -x docker/offline/cargo/bin/plant ]; then \
        echo "using the prebuilt binaries of docker/offline/cargo/bin"; \
        mkdir -p target/release; \
        cp docker/offline/cargo/bin/plant docker/offline/cargo/bin/controller docker/offline/cargo/bin/reference target/release/; \
    else \
        apt-get update; \
        apt-get install -y --no-install-recommends libssl-dev pkg-config; \
        rm -rf /var/lib/apt/lists/*; \
        cargo build --release --locked -p quad-nodes --bin plant --bin controller --bin reference; \
    fi; \
    mkdir -p /out; \
    cp target/release/plant target/release/controller target/release/reference /out/

FROM ${RUNTIME_IMAGE}
RUN apt-get update \
    && apt-get install -y --no-install-recommends libssl3 \
    && rm -rf /var/lib/apt/lists/*
RUN groupadd --system --gid 10001 quad \
    && useradd --system --uid 10001 --gid 10001 --home-dir /app --shell /usr/sbin/nologin quad \
    && mkdir -p /out \
    && chown 10001:10001 /out
COPY --from=build /out/ /usr/local/bin/
# The binaries run here, with the image's libraries (libssl3 among them): the
# build stage of a --prebuilt image is a bare Debian without them.
RUN plant --help >/dev/null && controller --help >/dev/null && reference --help >/dev/null
WORKDIR /app
COPY config config
# ROS_DISTRO: the nodes warn when it is unset. ROS_DOMAIN_ID: override per run.
ENV ROS_DISTRO=jazzy \
    ROS_DOMAIN_ID=0
USER 10001:10001
CMD ["plant", "--help"]
