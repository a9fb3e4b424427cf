# One station's daemon with the central store: its configuration, its data (the
# SQLite store, the outbox and the recordings) on a volume of its own, and a Service for
# the console and the API. One replica only: the daemon locks its data directory, and
# a second would refuse to start on it (strategy Recreate stops the old pod first).
apiVersion: v1
kind: ConfigMap
metadata:
  name: stagecal-bench-3
  labels:
    app.kubernetes.io/name: stagecal
    app.kubernetes.io/instance: bench-3
data:
  stagecal.toml: |
    [daemon]
    bind = "0.0.0.0:8750"
    recordings_dir = "/var/lib/stagecal/recordings"
    data_dir = "/var/lib/stagecal/var"
    allowed_hosts = ["stagecal-bench-3", "stagecal-bench-3.lab.svc.cluster.local"]

    [station]
    id = "bench-3"

    [store]
    # The password comes from PGPASSWORD (the Secret below), never from this file.
    url = "postgres://stagecal@stagecal-db.lab.svc.cluster.local:5432/stagecal"
---
apiVersion: apps/v1
kind: Deployment
metadata:
  name: stagecal-bench-3
  labels:
    app.kubernetes.io/name: stagecal
    app.kubernetes.io/instance: bench-3
spec:
  replicas: 1
  strategy:
    type: Recreate
  selector:
    matchLabels:
      app.kubernetes.io/name: stagecal
      app.kubernetes.io/instance: bench-3
  template:
    metadata:
      labels:
        app.kubernetes.io/name: stagecal
        app.kubernetes.io/instance: bench-3
      annotations:
        prometheus.io/scrape: "true"
        prometheus.io/port: "8750"
        prometheus.io/path: /metrics
    spec:
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 10001
        fsGroup: 10001
      terminationGracePeriodSeconds: 30
      containers:
        - name: stagecal
          image: registry.lab.example/stagecal:0.1.0
          command: ["stagecal", "serve", "--config", "/etc/stagecal/stagecal.toml"]
          ports:
            - name: http
              containerPort: 8750
          env:
            - name: PGPASSWORD
              valueFrom:
                secretKeyRef:
                  name: stagecal-central
                  key: password
            - name: STAGECAL_LOG
              value: info
          # Liveness only asks that the daemon answers: /healthz says 200 "degraded"
          # while the central store is down (the station works on), and a restart would
          # not bring the store back.
          livenessProbe:
            tcpSocket:
              port: http
            periodSeconds: 20
          readinessProbe:
            httpGet:
              path: /healthz
              port: http
            periodSeconds: 10
          resources:
            requests:
              cpu: 500m
              memory: 256Mi
            limits:
              memory: 1Gi
          volumeMounts:
            - name: config
              mountPath: /etc/stagecal
              readOnly: true
            - name: data
              mountPath: /var/lib/stagecal
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities:
              drop: ["ALL"]
      volumes:
        - name: config
          configMap:
            name: stagecal-bench-3
        - name: data
          persistentVolumeClaim:
            claimName: stagecal-bench-3
---
apiVersion: v1
kind: PersistentVolumeClaim
metadata:
  name: stagecal-bench-3
spec:
  accessModes: ["ReadWriteOnce"]
  resources:
    requests:
      storage: 500Gi
---
apiVersion: v1
kind: Service
metadata:
  name: stagecal-bench-3
spec:
  selector:
    app.kubernetes.io/name: stagecal
    app.kubernetes.io/instance: bench-3
  ports:
    - name: http
      port: 8750
      targetPort: http
