# The paper's split on GPU nodes: 2 inference replicas and 2 learner ranks, one GPU each, the CUDA image; the
# transport is TLS with per-service passwords and access control (the Secret the base generates).
#   kubectl apply -k deploy/k8s/overlays/gpu
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
resources:
  - ../../base
images:
  - name: optima
    newName: optima
    newTag: cuda                   # docker build --build-arg TORCH=torch==2.13.0 --build-arg TORCH_INDEX=... -t optima:cuda .
configMapGenerator:
  - name: optima-config
    behavior: merge
    files:
      - placement.yaml             # devices: cuda
patches:
  - target: {kind: StatefulSet, name: learner}
    patch: |-
      - {op: add, path: /spec/template/spec/containers/0/resources/limits/nvidia.com~1gpu, value: 1}
      - {op: add, path: /spec/template/spec/tolerations, value: [{key: nvidia.com/gpu, operator: Exists, effect: NoSchedule}]}
  - target: {kind: Deployment, name: inference}
    patch: |-
      - {op: add, path: /spec/template/spec/containers/0/resources/limits/nvidia.com~1gpu, value: 1}
      - {op: add, path: /spec/template/spec/tolerations, value: [{key: nvidia.com/gpu, operator: Exists, effect: NoSchedule}]}
