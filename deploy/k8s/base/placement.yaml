# Placement on Kubernetes: addresses, secrets and volumes only; everything else is optima.yaml (the embedded
# config). Services find each other through the router Service; learner ranks through the headless Service.
transport:
  router: tls/router:7447
  listen: [tls/0.0.0.0:7447]
  credentials: /secrets
  tls: /secrets/tls
learner:
  instances: 2                     # the StatefulSet's replicas (the buffer splits batches over them)
  dist_host: learner-0.learner     # rank 0 through the headless Service
  dist_port: 29500
inference:
  replicas: 2
metrics:
  bind: 0.0.0.0
  port: 9100
run:
  runs_dir: /data/runs
