# hadolint configuration for docker/*.Dockerfile (docker/run.sh runs
# `hadolint --config docker/.hadolint.yaml docker/*.Dockerfile`).
failure-threshold: info
ignored:
  # DL3008 "pin versions in apt-get install": the base image's tag pins the Debian
  # release (bookworm), and Debian's mirror keeps only the current version of each
  # package of a release, so a pinned `pkg=version` stops installing at the next
  # point release or security update. What is pinned exactly is what we control:
  # the Python wheels (tests/harness/requirements.txt) and the crates (Cargo.lock).
  - DL3008
