# DDS Security (SROS2) for the three nodes of compose.yaml: an override file,
# used together with it. Compose turns services on by profile but cannot switch
# a service's image, environment and volumes by one, so the secured variant is
# this file instead of a profile:
#
#   scripts/sros2-keystore.sh create /srv/keystore
#   chown -R 10001:10001 /srv/keystore/enclaves   # the nodes' user in the image
#   QUAD_KEYSTORE=/srv/keystore docker compose -f docker/compose.yaml \
#       -f docker/compose.secured.yaml up --build --exit-code-from plant
#
# Each node runs in its own enclave of the keystore (/plant, /controller,
# /reference) under ROS_SECURITY_STRATEGY=Enforce: a missing or unreadable
# enclave stops the node with an error naming the file, never an open
# participant. The keystore is mounted read-only. The image is compose.yaml's
# quadrotor-nodes: DDS Security is compiled into the nodes and switched on here,
# at run time, by the environment (as rcl does). The harness service (profile
# `harness`) is an unsecured rclpy participant: it sees nothing of a secured
# flight (docs/security.md), so it is not for use with this file.
#
#   QUAD_KEYSTORE   the keystore folder on the host (required)

x-keystore: &keystore
  volumes:
    - ${QUAD_KEYSTORE:?set QUAD_KEYSTORE to an SROS2 keystore (scripts/sros2-keystore.sh create DIR)}:/keystore:ro

x-secured-env: &secured-env
  ROS_SECURITY_ENABLE: "true"
  ROS_SECURITY_STRATEGY: Enforce
  ROS_SECURITY_KEYSTORE: /keystore

services:
  plant:
    <<: *keystore
    environment:
      <<: *secured-env
      ROS_SECURITY_ENCLAVE_OVERRIDE: /plant

  controller:
    <<: *keystore
    environment:
      <<: *secured-env
      ROS_SECURITY_ENCLAVE_OVERRIDE: /controller

  reference:
    <<: *keystore
    environment:
      <<: *secured-env
      ROS_SECURITY_ENCLAVE_OVERRIDE: /reference
