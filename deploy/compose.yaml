# OPTIMA under Docker Compose (or podman-compose): one image, the config the local launcher uses
# (optima/configs/local.yaml, mounted read-only) with compose/placement.yaml over it. Pick a profile:
#
#   docker compose -f deploy/compose.yaml -p optima --profile local up -d   one of each, for a 2-core box
#   docker compose -f deploy/compose.yaml -p optima --profile split up -d   the paper's 2 inference + 2 learners
#   docker compose -f deploy/compose.yaml -p optima --profile gpu up -d     the split on GPUs
#   ... up -d --scale actor=4                                               more actors, in any profile
#
# Build the image first (make image). TensorBoard: http://127.0.0.1:6006. docs/deployment.md has the rest.

x-podman:
  in_pod: false                    # podman-compose: plain containers, so restart policies apply to each

x-config: &config
  - ../optima/configs/local.yaml:/etc/optima/optima.yaml:ro
  - ./compose/placement.yaml:/etc/optima/placement.yaml:ro
  - secrets:/secrets:ro
  - runs:/data/runs

x-service: &service
  image: ${OPTIMA_IMAGE:-optima:latest}
  init: true                       # python as PID 1 would ignore SIGTERM
  restart: unless-stopped
  stop_grace_period: 30s
  volumes: *config
  depends_on:
    secrets:
      condition: service_completed_successfully
  healthcheck:
    test: [CMD, optima, health, --config, /etc/optima/optima.yaml, --config, /etc/optima/placement.yaml]
    interval: 15s
    timeout: 10s
    retries: 4
    start_period: 120s

x-gpu: &gpu
  resources:
    reservations:
      devices:
        - driver: nvidia
          count: 1
          capabilities: [gpu]

services:
  secrets:                         # passwords for every service and the router's TLS certificate, once
    image: ${OPTIMA_IMAGE:-optima:latest}
    init: true
    entrypoint: [optima, secrets]
    command: [--out, /secrets, --tls-host, router, --keep]
    volumes:
      - secrets:/secrets
    restart: "no"
    deploy:
      resources:
        limits: {cpus: "0.5", memory: 256m}

  router:
    <<: *service
    command: [router, --config, /etc/optima/optima.yaml, --config, /etc/optima/placement.yaml]
    ports:
      - 127.0.0.1:7447:7447        # attach a monitor from the host (with the secrets volume's credentials)
    deploy:
      resources:
        limits: {cpus: "0.5", memory: 512m}

  actor:                           # --scale actor=N
    <<: *service
    command: [actor, --config, /etc/optima/optima.yaml, --config, /etc/optima/placement.yaml]
    deploy:
      resources:
        limits: {cpus: "1.0", memory: 1g}

  tensorboard:
    image: ${OPTIMA_IMAGE:-optima:latest}
    init: true
    restart: unless-stopped
    entrypoint: [tensorboard]
    command: [--logdir, /data/runs, --bind_all, --port, "6006"]
    volumes:
      - runs:/data/runs:ro
    ports:
      - 127.0.0.1:6006:6006
    healthcheck:
      test: [CMD, python, -c, "import urllib.request; urllib.request.urlopen('http://127.0.0.1:6006', timeout=5)"]
      interval: 30s
      timeout: 10s
      retries: 3
    deploy:
      resources:
        limits: {cpus: "0.5", memory: 1g}

  # --- profile local: one buffer, one learner, one inference replica (the test profile, 2 cores) ---------------
  local-buffer:
    <<: *service
    profiles: [local]
    command: [buffer, --config, /etc/optima/optima.yaml, --config, /etc/optima/placement.yaml]
    deploy:
      resources:
        limits: {cpus: "1.0", memory: 2g}

  local-learner:
    <<: *service
    profiles: [local]
    command: [learner, --config, /etc/optima/optima.yaml, --config, /etc/optima/placement.yaml, --resume]
    deploy:
      resources:
        limits: {cpus: "1.0", memory: 3g}

  local-inference:
    <<: *service
    profiles: [local]
    command: [inference, --config, /etc/optima/optima.yaml, --config, /etc/optima/placement.yaml]
    deploy:
      resources:
        limits: {cpus: "1.0", memory: 1g}

  # --- profiles split and gpu: the paper's 2 inference + 2 learners (learner ranks sync gradients) ----------
  buffer:
    <<: *service
    profiles: [split, gpu]
    command: [buffer, --config, /etc/optima/optima.yaml, --config, /etc/optima/placement.yaml,
              --set, learner.instances=2]
    deploy:
      resources:
        limits: {cpus: "2.0", memory: 4g}

  learner-0:
    <<: *service
    profiles: [split]
    command: [learner, --config, /etc/optima/optima.yaml, --config, /etc/optima/placement.yaml,
              --set, learner.instances=2, --instance, "0", --resume]
    deploy:
      resources:
        limits: {cpus: "2.0", memory: 4g}

  learner-1:
    <<: *service
    profiles: [split]
    command: [learner, --config, /etc/optima/optima.yaml, --config, /etc/optima/placement.yaml,
              --set, learner.instances=2, --instance, "1", --resume]
    deploy:
      resources:
        limits: {cpus: "2.0", memory: 4g}

  inference-0:
    <<: *service
    profiles: [split]
    command: [inference, --config, /etc/optima/optima.yaml, --config, /etc/optima/placement.yaml,
              --instance, "0"]
    deploy:
      resources:
        limits: {cpus: "2.0", memory: 2g}

  inference-1:
    <<: *service
    profiles: [split]
    command: [inference, --config, /etc/optima/optima.yaml, --config, /etc/optima/placement.yaml,
              --instance, "1"]
    deploy:
      resources:
        limits: {cpus: "2.0", memory: 2g}

  gpu-learner-0:
    <<: *service
    profiles: [gpu]
    networks:
      default:
        aliases: [learner-0]       # the rendezvous address of placement.yaml
    command: [learner, --config, /etc/optima/optima.yaml, --config, /etc/optima/placement.yaml,
              --set, learner.instances=2, --set, learner.device=cuda, --instance, "0", --resume]
    deploy:
      <<: *gpu
  gpu-learner-1:
    <<: *service
    profiles: [gpu]
    command: [learner, --config, /etc/optima/optima.yaml, --config, /etc/optima/placement.yaml,
              --set, learner.instances=2, --set, learner.device=cuda, --instance, "1", --resume]
    deploy:
      <<: *gpu
  gpu-inference-0:
    <<: *service
    profiles: [gpu]
    command: [inference, --config, /etc/optima/optima.yaml, --config, /etc/optima/placement.yaml,
              --set, inference.device=cuda, --instance, "0"]
    deploy:
      <<: *gpu
  gpu-inference-1:
    <<: *service
    profiles: [gpu]
    command: [inference, --config, /etc/optima/optima.yaml, --config, /etc/optima/placement.yaml,
              --set, inference.device=cuda, --instance, "1"]
    deploy:
      <<: *gpu

volumes:
  secrets: {}
  runs: {}
