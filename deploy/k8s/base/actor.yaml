apiVersion: apps/v1
kind: Deployment
metadata:
  name: actor
spec:
  replicas: 2                      # scale freely: kubectl scale deploy/actor --replicas=N, or the HPA below
  selector:
    matchLabels: {app.kubernetes.io/name: actor}
  template:
    metadata:
      labels: {app.kubernetes.io/name: actor}
      annotations: {prometheus.io/scrape: "true", prometheus.io/port: "9100", prometheus.io/path: /metrics}
    spec:
      securityContext: {runAsNonRoot: true, runAsUser: 10001, runAsGroup: 10001, fsGroup: 10001}
      containers:
        - name: actor
          image: optima:latest
          imagePullPolicy: IfNotPresent
          args: [actor, --config, /etc/optima/optima.yaml, --config, /etc/optima/placement.yaml]
          ports: [{name: metrics, containerPort: 9100}]
          readinessProbe: {httpGet: {path: /readyz, port: metrics}, periodSeconds: 10}
          livenessProbe: {httpGet: {path: /livez, port: metrics}, initialDelaySeconds: 60, periodSeconds: 20, failureThreshold: 4}
          resources:
            requests: {cpu: "1", memory: 512Mi}
            limits: {cpu: "1", memory: 1Gi}
          volumeMounts:
            - {name: config, mountPath: /etc/optima, readOnly: true}
            - {name: credentials, mountPath: /secrets, readOnly: true}
            - {name: tls, mountPath: /secrets/tls, readOnly: true}
      volumes:
        - name: config
          configMap: {name: optima-config}
        - name: credentials
          secret:
            secretName: optima-secrets
            defaultMode: 0400
            items: [{key: actor.password, path: actor.password}]
        - name: tls
          secret:
            secretName: optima-secrets
            items: [{key: ca.pem, path: ca.pem}]
---
# An example: more actors while they are CPU-bound (the buffer's backpressure keeps extra ones idle, not wasteful)
apiVersion: autoscaling/v2
kind: HorizontalPodAutoscaler
metadata:
  name: actor
spec:
  scaleTargetRef: {apiVersion: apps/v1, kind: Deployment, name: actor}
  minReplicas: 2
  maxReplicas: 16
  metrics:
    - type: Resource
      resource: {name: cpu, target: {type: Utilization, averageUtilization: 80}}
