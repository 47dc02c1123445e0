# The node pair (plant and controller) and the reference, each in a container of
# its own (its own host name and address on one bridge network), on one DDS
# domain; the rclpy harness is an optional service (profile `harness`).
#
#   docker compose -f docker/compose.yaml up                 # flies the paper scenario
#   docker compose -f docker/compose.yaml up --exit-code-from plant   # ... and stops with the plant
#
# Chosen by environment variables (defaults in brackets):
#   SCENARIO        a file name under config/scenarios, without .yaml [paper]
#   CONTROLLER      pid | backstepping | integral_backstepping [integral_backstepping]
#   TIMING_MODE     lockstep | realtime [lockstep]
#   ROS_DOMAIN_ID   the DDS domain of all four [0]
#   REALTIME_PRIORITY  SCHED_FIFO priority of plant and controller, 0 = normal
#                   scheduling [0]; the services may use it (SYS_NICE and IPC_LOCK
#                   below), the host's kernel and engine decide the rest
#   QUAD_SUBNET, QUAD_IP_PREFIX   the bridge network's subnet and its first three
#                   octets [172.28.117.0/24, 172.28.117]: fixed addresses, so a host
#                   cut off and reconnected gets its address back
# The plant writes metrics.json and the CSV to the volume `out` (/out in the
# plant and the harness); `quadsim report` draws the plots from them on the host.
# With DDS Security (SROS2): add `-f docker/compose.secured.yaml` (its header says
# how). docs/docker.md says more.
#
# Works with Compose v2 (`docker compose`) and with docker-compose 1.29.

x-node: &node
  image: quadrotor-nodes:latest
  build:
    context: ..
    dockerfile: docker/nodes.Dockerfile
  environment:
    ROS_DOMAIN_ID: ${ROS_DOMAIN_ID:-0}
  init: true
  stop_grace_period: 5s
  # What `realtime_priority` needs: SCHED_FIFO (SYS_NICE) and mlockall
  # (IPC_LOCK). Unused while it is 0. Raised rtprio/memlock ulimits are left out:
  # an engine whose own limits are lower refuses to start the container at all
  # ("error setting rlimit type 14", seen on the project's CI machine); where the
  # host allows it, add `ulimits: {rtprio: 99, memlock: {soft: -1, hard: -1}}` in
  # an override file. These capabilities are effective only for a process run
  # as root in the container (the image's user is 10001), and SCHED_FIFO also
  # needs a real-time budget for the container's cgroup (cgroup v1 with RT group
  # scheduling: `cpu_rt_runtime`, and the engine's own budget): the override
  # that granted it on the project's machine is in docs/docker.md ("Real-time
  # priority in a container").
  cap_add:
    - SYS_NICE
    - IPC_LOCK

services:
  plant:
    <<: *node
    hostname: plant
    command:
      - plant
      - --ros-args
      - -p
      - scenario_file:=config/scenarios/${SCENARIO:-paper}.yaml
      - -p
      - timing_mode:=${TIMING_MODE:-lockstep}
      - -p
      - run_label:=${CONTROLLER:-integral_backstepping}
      - -p
      - output_dir:=/out
      - -p
      - realtime_priority:=${REALTIME_PRIORITY:-0}
    volumes:
      - out:/out
    networks:
      dds:
        ipv4_address: ${QUAD_IP_PREFIX:-172.28.117}.10

  controller:
    <<: *node
    hostname: controller
    command:
      - controller
      - --ros-args
      - -p
      - scenario_file:=config/scenarios/${SCENARIO:-paper}.yaml
      - -p
      - controller_type:=${CONTROLLER:-integral_backstepping}
      - -p
      - realtime_priority:=${REALTIME_PRIORITY:-0}
    networks:
      dds:
        ipv4_address: ${QUAD_IP_PREFIX:-172.28.117}.11

  reference:
    <<: *node
    hostname: reference
    command:
      - reference
      - --ros-args
      - -p
      - scenario_file:=config/scenarios/${SCENARIO:-paper}.yaml
      - -p
      - realtime_priority:=${REALTIME_PRIORITY:-0}
    networks:
      dds:
        ipv4_address: ${QUAD_IP_PREFIX:-172.28.117}.12

  # Optional: `docker compose -f docker/compose.yaml --profile harness up` (see docs/docker.md
  # for the order that lets it see the whole flight).
  harness:
    image: quadrotor-harness:latest
    build:
      context: ..
      dockerfile: docker/harness.Dockerfile
    profiles: [harness]
    hostname: harness
    init: true
    environment:
      ROS_DOMAIN_ID: ${ROS_DOMAIN_ID:-0}
      # 0: report the figures without comparing them with docs/flight-core-results.md
      QUAD_CHECK_THRESHOLD: ${QUAD_CHECK_THRESHOLD:-1}
    command:
      - python
      - docker/check_flight.py
      - --scenario
      - ${SCENARIO:-paper}
      - --controller
      - ${CONTROLLER:-integral_backstepping}
      - --mode
      - ${TIMING_MODE:-lockstep}
      - --plant-metrics
      - /out/metrics.json
      - --json-out
      - /tmp/check_flight.json
    volumes:
      - out:/out:ro
    networks:
      dds:
        ipv4_address: ${QUAD_IP_PREFIX:-172.28.117}.20

networks:
  dds:
    driver: bridge
    ipam:
      config:
        - subnet: ${QUAD_SUBNET:-172.28.117.0/24}

volumes:
  out:
