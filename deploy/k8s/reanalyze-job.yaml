# Re-analysis of the archive on a cluster: an Indexed Job of N pods, each running
# `stagecal reanalyze --shard N` on its share (the pod's index comes from
# JOB_COMPLETION_INDEX, which Kubernetes sets for completionMode: Indexed). A failed
# pod's index is retried; the work is keyed by recording and analysis version, so a
# retry finishes only what is missing (deploy/k8s/README.md).
apiVersion: batch/v1
kind: Job
metadata:
  name: stagecal-reanalyze
  labels:
    app.kubernetes.io/name: stagecal
    app.kubernetes.io/component: reanalyze
spec:
  completionMode: Indexed
  completions: 8
  parallelism: 8
  backoffLimitPerIndex: 3
  maxFailedIndexes: 8
  template:
    metadata:
      labels:
        app.kubernetes.io/name: stagecal
        app.kubernetes.io/component: reanalyze
    spec:
      restartPolicy: Never
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 10001
      containers:
        - name: reanalyze
          # The image of deploy/Containerfile, pushed to the lab's registry.
          image: registry.lab.example/stagecal:0.1.0
          command: ["stagecal", "reanalyze", "--archive", "/archive", "--store", "$(STAGECAL_STORE)", "--shard", "8"]
          env:
            - name: STAGECAL_STORE
              valueFrom:
                secretKeyRef:
                  name: stagecal-central
                  key: url
            - name: PGPASSWORD
              valueFrom:
                secretKeyRef:
                  name: stagecal-central
                  key: password
            - name: STAGECAL_LOG
              value: info
          resources:
            requests:
              cpu: "2"
              memory: 512Mi
            limits:
              memory: 1Gi
          volumeMounts:
            - name: archive
              mountPath: /archive
              readOnly: true
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities:
              drop: ["ALL"]
      volumes:
        - name: archive
          persistentVolumeClaim:
            claimName: stagecal-archive
            readOnly: true
