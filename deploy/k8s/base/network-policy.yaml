# Only the project's pods reach the router; learner ranks talk to each other (gloo opens further ports between
# them); metrics and probes stay reachable for Prometheus and the kubelet.
apiVersion: networking.k8s.io/v1
kind: NetworkPolicy
metadata:
  name: router
spec:
  podSelector:
    matchLabels: {app.kubernetes.io/name: router}
  policyTypes: [Ingress]
  ingress:
    - from:
        - podSelector:
            matchLabels: {app.kubernetes.io/part-of: optima}
      ports: [{port: 7447, protocol: TCP}]
    - ports: [{port: 9100, protocol: TCP}]
---
apiVersion: networking.k8s.io/v1
kind: NetworkPolicy
metadata:
  name: learner
spec:
  podSelector:
    matchLabels: {app.kubernetes.io/name: learner}
  policyTypes: [Ingress]
  ingress:
    - from:
        - podSelector:
            matchLabels: {app.kubernetes.io/name: learner}
    - ports: [{port: 9100, protocol: TCP}]
