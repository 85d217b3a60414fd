apiVersion: apps/v1
kind: Deployment
metadata:
  name: router
spec:
  replicas: 1
  selector:
    matchLabels: {app.kubernetes.io/name: router}
  template:
    metadata:
      labels: {app.kubernetes.io/name: router}
      annotations: {prometheus.io/scrape: "true", prometheus.io/port: "9100", prometheus.io/path: /metrics}
    spec:
      securityContext: {runAsNonRoot: true, runAsUser: 10001, runAsGroup: 10001, fsGroup: 10001}
      containers:
        - name: router
          image: optima:latest
          imagePullPolicy: IfNotPresent
          args: [router, --config, /etc/optima/optima.yaml, --config, /etc/optima/placement.yaml]
          ports:
            - {name: zenoh, containerPort: 7447}
            - {name: metrics, containerPort: 9100}
          readinessProbe: {httpGet: {path: /readyz, port: metrics}, periodSeconds: 5}
          livenessProbe: {httpGet: {path: /livez, port: metrics}, periodSeconds: 15, failureThreshold: 4}
          resources:
            requests: {cpu: 250m, memory: 256Mi}
            limits: {cpu: "1", memory: 512Mi}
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
            items: [{key: users.txt, path: users.txt}]
        - name: tls
          secret:
            secretName: optima-secrets
            defaultMode: 0400
            items:
              - {key: ca.pem, path: ca.pem}
              - {key: router.pem, path: router.pem}
              - {key: router.key, path: router.key}
---
apiVersion: v1
kind: Service
metadata:
  name: router
spec:
  selector: {app.kubernetes.io/name: router}
  ports:
    - {name: zenoh, port: 7447, targetPort: zenoh}
