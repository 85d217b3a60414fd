# Placement on Kubernetes, overlay local (one learner, one inference replica): addresses, secrets and volumes only; everything else is optima.yaml (the embedded
# config). Services find each other through the router Service; learner ranks through the headless Service.
transport:
  router: tls/router:7447
  listen: [tls/0.0.0.0:7447]
  credentials: /secrets
  tls: /secrets/tls
learner:
  instances: 1
  dist_host: learner-0.learner     # rank 0 through the headless Service
  dist_port: 29500
inference:
  replicas: 1
metrics:
  bind: 0.0.0.0
  port: 9100
run:
  runs_dir: /data/runs
