# server/: dem-server (gRPC JobService + WorkerService over a durable SQLite queue).
