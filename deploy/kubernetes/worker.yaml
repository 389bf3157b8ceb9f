# dem-workers: scale with `kubectl scale deployment demservice-worker --replicas=N`. Each worker runs
# one job at a time on DEM_WORKER_THREADS threads; give it as many CPUs (requests = limits = threads).
# On SIGTERM (scale-down, rollout) a worker checkpoints its job and hands it back, hence the grace period.
apiVersion: apps/v1
kind: Deployment
metadata:
  name: demservice-worker
  labels:
    app.kubernetes.io/name: dem-worker
    app.kubernetes.io/part-of: demservice
spec:
  replicas: 2
  selector:
    matchLabels:
      app.kubernetes.io/name: dem-worker
  template:
    metadata:
      labels:
        app.kubernetes.io/name: dem-worker
        app.kubernetes.io/part-of: demservice
    spec:
      securityContext:
        runAsUser: 10001
        runAsGroup: 10001
      terminationGracePeriodSeconds: 120
      containers:
        - name: dem-worker
          image: demservice:latest
          command: ["dem-worker"]
          args: ["--server", "demservice-server:50051", "--threads", "2",
                 "--token-file", "/etc/demservice/worker-token"]
          volumeMounts:
            - name: tokens
              mountPath: /etc/demservice
              readOnly: true
          resources:
            requests:
              cpu: "2"
              memory: 512Mi
            limits:
              cpu: "2"
              memory: 2Gi
      volumes:
        - name: tokens
          secret:
            secretName: demservice-tokens
            items:
              - key: worker-token
                path: worker-token
            defaultMode: 0440
