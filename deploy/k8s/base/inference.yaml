apiVersion: apps/v1
kind: Deployment
metadata:
  name: inference
spec:
  replicas: 2                      # actors find replicas by their liveliness tokens and fail over
  selector:
    matchLabels: {app.kubernetes.io/name: inference}
  template:
    metadata:
      labels: {app.kubernetes.io/name: inference}
      annotations: {prometheus.io/scrape: "true", prometheus.io/port: "9100", prometheus.io/path: /metrics}
    spec:
      securityContext: {runAsNonRoot: true, runAsUser: 10001, runAsGroup: 10001, fsGroup: 10001}
      containers:
        - name: inference
          image: optima:latest
          imagePullPolicy: IfNotPresent
          # --instance auto: a replica number from the pod's host name, so Deployment replicas answer apart
          args: [inference, --config, /etc/optima/optima.yaml, --config, /etc/optima/placement.yaml,
                 --instance, auto]
          ports: [{name: metrics, containerPort: 9100}]
          readinessProbe: {httpGet: {path: /readyz, port: metrics}, periodSeconds: 10}
          livenessProbe: {httpGet: {path: /livez, port: metrics}, initialDelaySeconds: 60, periodSeconds: 20, failureThreshold: 4}
          resources:
            requests: {cpu: "1", memory: 1Gi}
            limits: {cpu: "2", memory: 2Gi}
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
            items: [{key: inference.password, path: inference.password}]
        - name: tls
          secret:
            secretName: optima-secrets
            items: [{key: ca.pem, path: ca.pem}]
