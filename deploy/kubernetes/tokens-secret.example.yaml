# The server's token file and the workers' token as one Secret. An example: make your own tokens
# (openssl rand -hex 32), or create it from files:
#   kubectl create secret generic demservice-tokens --from-file=tokens=./tokens --from-file=worker-token=./worker.token
apiVersion: v1
kind: Secret
metadata:
  name: demservice-tokens
  labels:
    app.kubernetes.io/part-of: demservice
type: Opaque
stringData:
  # NAME ROLE[,ROLE] TOKEN per line (deploy/tokens.example explains the format).
  tokens: |
    alice     submit  3f0c9a1e7b5d4c2a8e6f1b3d5a7c9e0f2b4d6f8a0c2e4a6b8d0f2a4c6e8b0d2f
    workers   worker  c4e6a8b0d2f4a6c8e0b2d4f6a8c0e2b4d6f8a0c2e4b6d8f0a2c4e6b8d0f2a4c6
  # The token of the "workers" line, for the worker Deployment.
  worker-token: c4e6a8b0d2f4a6c8e0b2d4f6a8c0e2b4d6f8a0c2e4b6d8f0a2c4e6b8d0f2a4c6
