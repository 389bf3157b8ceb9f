# dem-server: one replica (the SQLite file has one writer), its database on a persistent volume that
# follows the pod, tokens from the demservice-tokens Secret. The Service gives workers and demctl a
# stable address: demservice-server:50051 inside the cluster; the dashboard and /metrics (same
# tokens) are on demservice-server:8080 (port-forward it, or put an Ingress with TLS in front).
# Image: deploy/Dockerfile, pushed as demservice:latest (change the image below to your registry's).
apiVersion: v1
kind: Service
metadata:
  name: demservice-server
  labels:
    app.kubernetes.io/name: dem-server
    app.kubernetes.io/part-of: demservice
spec:
  selector:
    app.kubernetes.io/name: dem-server
  ports:
    - name: grpc
      port: 50051
      targetPort: grpc
    - name: http
      port: 8080
      targetPort: http
---
apiVersion: apps/v1
kind: StatefulSet
metadata:
  name: demservice-server
  labels:
    app.kubernetes.io/name: dem-server
    app.kubernetes.io/part-of: demservice
spec:
  serviceName: demservice-server
  replicas: 1
  selector:
    matchLabels:
      app.kubernetes.io/name: dem-server
  template:
    metadata:
      labels:
        app.kubernetes.io/name: dem-server
        app.kubernetes.io/part-of: demservice
    spec:
      securityContext:
        runAsUser: 10001
        runAsGroup: 10001
        fsGroup: 10001
      terminationGracePeriodSeconds: 30
      containers:
        - name: dem-server
          image: demservice:latest
          command: ["dem-server"]
          args: ["--listen", "0.0.0.0:50051", "--http", "0.0.0.0:8080", "--db", "/var/lib/demservice/demservice.db",
                 "--tokens", "/etc/demservice/tokens"]
          ports:
            - name: grpc
              containerPort: 50051
            - name: http
              containerPort: 8080
          volumeMounts:
            - name: data
              mountPath: /var/lib/demservice
            - name: tokens
              mountPath: /etc/demservice
              readOnly: true
          readinessProbe:
            tcpSocket:
              port: grpc
            periodSeconds: 5
          livenessProbe:
            tcpSocket:
              port: grpc
            periodSeconds: 20
          resources:
            requests:
              cpu: 250m
              memory: 256Mi
      volumes:
        - name: tokens
          secret:
            secretName: demservice-tokens
            items:
              - key: tokens
                path: tokens
            # Owner root, group the fsGroup: readable by the server only (dem-server warns that the
            # group may read it; it refuses only a file others or the group may write).
            defaultMode: 0440
  volumeClaimTemplates:
    - metadata:
        name: data
      spec:
        accessModes: ["ReadWriteOnce"]
        resources:
          requests:
            storage: 10Gi
