apiVersion: apps/v1
kind: StatefulSet
metadata:
  name: learner
spec:
  replicas: 2                      # = learner.instances in placement.yaml; ranks sum gradients (torch.distributed)
  serviceName: learner
  podManagementPolicy: Parallel    # the ranks rendezvous with each other: start them together
  selector:
    matchLabels: {app.kubernetes.io/name: learner}
  template:
    metadata:
      labels: {app.kubernetes.io/name: learner}
      annotations: {prometheus.io/scrape: "true", prometheus.io/port: "9100", prometheus.io/path: /metrics}
    spec:
      securityContext: {runAsNonRoot: true, runAsUser: 10001, runAsGroup: 10001, fsGroup: 10001}
      containers:
        - name: learner
          image: optima:latest
          imagePullPolicy: IfNotPresent
          args: [learner, --config, /etc/optima/optima.yaml, --config, /etc/optima/placement.yaml,
                 --instance, $(RANK), --resume]
          env:
            - name: RANK             # the pod's ordinal (learner-0 is rank 0)
              valueFrom: {fieldRef: {fieldPath: "metadata.labels['apps.kubernetes.io/pod-index']"}}
          ports:
            - {name: metrics, containerPort: 9100}
            - {name: rendezvous, containerPort: 29500}
          readinessProbe: {httpGet: {path: /readyz, port: metrics}, periodSeconds: 10}
          livenessProbe: {httpGet: {path: /livez, port: metrics}, initialDelaySeconds: 60, periodSeconds: 20, failureThreshold: 4}
          resources:
            requests: {cpu: "2", memory: 2Gi}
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
            items: [{key: learner.password, path: learner.password}]
        - name: tls
          secret:
            secretName: optima-secrets
            items: [{key: ca.pem, path: ca.pem}]
  volumeClaimTemplates:
    - metadata:
        name: runs                 # checkpoints, published.json, TensorBoard logs (rank 0 writes them)
      spec:
        accessModes: [ReadWriteOnce]
        resources: {requests: {storage: 5Gi}}
---
apiVersion: v1
kind: Service
metadata:
  name: learner
spec:
  clusterIP: None                  # headless: learner-0.learner is rank 0, the rendezvous
  publishNotReadyAddresses: true   # the ranks meet before either is ready
  selector: {app.kubernetes.io/name: learner}
  ports:
    - {name: rendezvous, port: 29500, targetPort: rendezvous}
    - {name: metrics, port: 9100, targetPort: metrics}
---
apiVersion: policy/v1
kind: PodDisruptionBudget
metadata:
  name: learner
spec:
  maxUnavailable: 0                # a voluntary eviction of one rank stops both: drain learners deliberately
  selector:
    matchLabels: {app.kubernetes.io/name: learner}
