apiVersion: apps/v1
kind: Deployment
metadata:
  name: buffer
spec:
  replicas: 1                      # one central buffer (its state is on the PVC)
  strategy: {type: Recreate}
  selector:
    matchLabels: {app.kubernetes.io/name: buffer}
  template:
    metadata:
      labels: {app.kubernetes.io/name: buffer}
      annotations: {prometheus.io/scrape: "true", prometheus.io/port: "9100", prometheus.io/path: /metrics}
    spec:
      securityContext: {runAsNonRoot: true, runAsUser: 10001, runAsGroup: 10001, fsGroup: 10001}
      containers:
        - name: buffer
          image: optima:latest
          imagePullPolicy: IfNotPresent
          args: [buffer, --config, /etc/optima/optima.yaml, --config, /etc/optima/placement.yaml]
          ports: [{name: metrics, containerPort: 9100}]
          readinessProbe: {httpGet: {path: /readyz, port: metrics}, periodSeconds: 10}
          livenessProbe: {httpGet: {path: /livez, port: metrics}, initialDelaySeconds: 60, periodSeconds: 20, failureThreshold: 4}
          resources:
            requests: {cpu: "1", memory: 2Gi}
            limits: {cpu: "2", memory: 4Gi}
          volumeMounts:
            - {name: config, mountPath: /etc/optima, readOnly: true}
            - {name: credentials, mountPath: /secrets, readOnly: true}
            - {name: tls, mountPath: /secrets/tls, readOnly: true}
            - {name: runs, mountPath: /data/runs}
      volumes:
        - name: config
          configMap: {name: optima-config}
        - name: credentials
          secret:
            secretName: optima-secrets
            defaultMode: 0400
            items: [{key: buffer.password, path: buffer.password}]
        - name: tls
          secret:
            secretName: optima-secrets
            items: [{key: ca.pem, path: ca.pem}]
        - name: runs
          persistentVolumeClaim: {claimName: buffer-state}
---
apiVersion: v1
kind: PersistentVolumeClaim
metadata:
  name: buffer-state
spec:
  accessModes: [ReadWriteOnce]
  resources: {requests: {storage: 2Gi}}
---
apiVersion: v1
kind: Service
metadata:
  name: buffer
spec:
  selector: {app.kubernetes.io/name: buffer}
  ports: [{name: metrics, port: 9100, targetPort: metrics}]
