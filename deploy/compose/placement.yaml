# Placement under compose: addresses, secrets and volumes only. Everything else comes from the config the
# local launcher uses (optima/configs/local.yaml), mounted beside this file; each service reads both
# (`--config optima.yaml --config placement.yaml`, the second merged into the first key by key).
transport:
  router: tls/router:7447          # every service connects here, by the compose service name
  listen: [tls/0.0.0.0:7447]       # the router listens on every address of its container
  credentials: /secrets            # written by the one-shot `secrets` service (optima secrets --keep)
  tls: /secrets/tls
learner:
  dist_host: learner-0             # the torch.distributed rendezvous on rank 0 (profiles with 2 learners)
  dist_port: 29500
metrics:
  bind: 0.0.0.0                    # /metrics, /livez, /readyz for healthchecks and Prometheus
  port: 9100
run:
  runs_dir: /data/runs             # the `runs` volume: checkpoints, buffer state, TensorBoard logs
