# OPTIMA on Kubernetes: the paper's split (2 inference replicas, 2 learner ranks), actors to scale, one router,
# one buffer. Use an overlay: kubectl apply -k deploy/k8s/overlays/local (or gpu). docs/deployment.md.
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
namespace: optima
labels:
  - pairs:
      app.kubernetes.io/part-of: optima
    includeTemplates: true
resources:
  - namespace.yaml
  - router.yaml
  - buffer.yaml
  - learner.yaml
  - inference.yaml
  - actor.yaml
  - network-policy.yaml
configMapGenerator:
  - name: optima-config
    files:
      - optima.yaml                # a copy of optima/configs/local.yaml (tests/test_deploy.py keeps them equal)
      - placement.yaml
# `optima secrets --out deploy/k8s/base/secrets --tls-host router --tls-host router.optima.svc` writes these
# (make k8s-secrets); each pod mounts only its own password, the router also the dictionary and its TLS key.
secretGenerator:
  - name: optima-secrets
    files:
      - secrets/users.txt
      - secrets/actor.password
      - secrets/inference.password
      - secrets/buffer.password
      - secrets/learner.password
      - secrets/launcher.password
      - ca.pem=secrets/tls/ca.pem
      - router.pem=secrets/tls/router.pem
      - router.key=secrets/tls/router.key
