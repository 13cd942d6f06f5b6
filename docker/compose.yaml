# The 8-room building as one container per ROS 2 node.
#
#   ./run setup && .venv/bin/agrefine keys init docker/keystore --problem config/building8.yaml
#   cd docker
#   RUN_ID=$(date +%Y%m%d-%H%M%S) docker compose up --build \
#       --abort-on-container-exit --exit-code-from coordinator
#
# Keys: every message a node acts on is signed (agrefine.trust.signing), so the keystore is
# made once, first (the command above, from the repository root; KEYSTORE=DIR picks another
# directory, relative to docker/), and each signing service mounts only what it needs: the
# manifest, the public keys and its own private key (read-only), named by AGREFINE_KEYSTORE.
# The recorder signs nothing and mounts none. The containers run as uid 1000: make the keystore
# as that user (or `chown -R 1000 docker/keystore`), its private keys stay 0600. Keep it out of
# ../runs, which every container mounts.
#
# --exit-code-from coordinator is the compose equivalent of the launch file's
# `on_exit: shutdown` on the coordinator: when it exits, everything stops and its exit
# status (0 = plan satisfied) becomes the exit status of `docker compose up`.
#
# Networking: every node uses ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST (no multicast, no
# traffic off the machine), so all containers must share one network namespace:
# `network_mode: host` does that (nothing is published on other interfaces with
# LOCALHOST). Fast DDS also uses shared memory between processes it believes are on the
# same host, so the containers share the host IPC namespace (`ipc: host`); without it
# nodes discover each other but exchange no data. Pick a ROS_DOMAIN_ID that no other ROS
# graph on this machine uses.
#
# All services write into the same run directory ./runs/$RUN_ID (bag from the recorder,
# controller files, logs); use a fresh RUN_ID per run (the recorder refuses to overwrite a bag).
# The containers run as uid 1000 (the image's user `agrefine`): ../runs must be writable by it.
# As in the launch file: every node has its own name (S1…S5, coordinator, simulator,
# recorder), the subsystems and the coordinator run on sim time (their default), and the
# coordinator starts the loop only once the recorder subscribed (wait_for_node), after the
# recorder's container started (depends_on).

x-agrefine: &agrefine
  image: agrefine:latest
  build:
    context: ..
    dockerfile: docker/Dockerfile
  network_mode: host
  ipc: host
  init: true                 # tini as PID 1: signals are forwarded, zombies reaped
  stop_signal: SIGTERM
  stop_grace_period: 10s
  environment: &environment
    ROS_AUTOMATIC_DISCOVERY_RANGE: LOCALHOST
    ROS_DOMAIN_ID: ${ROS_DOMAIN_ID:-42}
    AGREFINE_RUN_DIR: /app/runs/${RUN_ID:-compose}
  volumes:
    - ../runs:/app/runs

# A signing service: the keystore's manifest and public keys, and the service's own private key.
x-signing: &signing
  <<: *agrefine
  environment:
    <<: *environment
    AGREFINE_KEYSTORE: /app/keystore

services:
  S1:
    <<: *signing
    command: [node, subsystem, --ros-args, -r, "__node:=S1", -p, "problem:=config/building8.yaml", -p, "subsystem:=S1"]
    volumes:
      - ../runs:/app/runs
      - ${KEYSTORE:-./keystore}/manifest.json:/app/keystore/manifest.json:ro
      - ${KEYSTORE:-./keystore}/public:/app/keystore/public:ro
      - ${KEYSTORE:-./keystore}/private/S1.key:/app/keystore/private/S1.key:ro
  S2:
    <<: *signing
    command: [node, subsystem, --ros-args, -r, "__node:=S2", -p, "problem:=config/building8.yaml", -p, "subsystem:=S2"]
    volumes:
      - ../runs:/app/runs
      - ${KEYSTORE:-./keystore}/manifest.json:/app/keystore/manifest.json:ro
      - ${KEYSTORE:-./keystore}/public:/app/keystore/public:ro
      - ${KEYSTORE:-./keystore}/private/S2.key:/app/keystore/private/S2.key:ro
  S3:
    <<: *signing
    command: [node, subsystem, --ros-args, -r, "__node:=S3", -p, "problem:=config/building8.yaml", -p, "subsystem:=S3"]
    volumes:
      - ../runs:/app/runs
      - ${KEYSTORE:-./keystore}/manifest.json:/app/keystore/manifest.json:ro
      - ${KEYSTORE:-./keystore}/public:/app/keystore/public:ro
      - ${KEYSTORE:-./keystore}/private/S3.key:/app/keystore/private/S3.key:ro
  S4:
    <<: *signing
    command: [node, subsystem, --ros-args, -r, "__node:=S4", -p, "problem:=config/building8.yaml", -p, "subsystem:=S4"]
    volumes:
      - ../runs:/app/runs
      - ${KEYSTORE:-./keystore}/manifest.json:/app/keystore/manifest.json:ro
      - ${KEYSTORE:-./keystore}/public:/app/keystore/public:ro
      - ${KEYSTORE:-./keystore}/private/S4.key:/app/keystore/private/S4.key:ro
  S5:
    <<: *signing
    command: [node, subsystem, --ros-args, -r, "__node:=S5", -p, "problem:=config/building8.yaml", -p, "subsystem:=S5"]
    volumes:
      - ../runs:/app/runs
      - ${KEYSTORE:-./keystore}/manifest.json:/app/keystore/manifest.json:ro
      - ${KEYSTORE:-./keystore}/public:/app/keystore/public:ro
      - ${KEYSTORE:-./keystore}/private/S5.key:/app/keystore/private/S5.key:ro
  coordinator:
    <<: *signing
    command: [node, coordinator, --ros-args, -r, "__node:=coordinator", -p, "problem:=config/building8.yaml", -p, "wait_for_node:=recorder"]
    depends_on: [recorder]
    volumes:
      - ../runs:/app/runs
      - ${KEYSTORE:-./keystore}/manifest.json:/app/keystore/manifest.json:ro
      - ${KEYSTORE:-./keystore}/public:/app/keystore/public:ro
      - ${KEYSTORE:-./keystore}/private/coordinator.key:/app/keystore/private/coordinator.key:ro
  simulator:
    <<: *signing
    command: [node, simulator, --ros-args, -r, "__node:=simulator", -p, "problem:=config/building8.yaml"]
    volumes:
      - ../runs:/app/runs
      - ${KEYSTORE:-./keystore}/manifest.json:/app/keystore/manifest.json:ro
      - ${KEYSTORE:-./keystore}/public:/app/keystore/public:ro
      - ${KEYSTORE:-./keystore}/private/simulator.key:/app/keystore/private/simulator.key:ro
  recorder:
    <<: *agrefine
    command: [node, recorder, --ros-args, -r, "__node:=recorder"]
