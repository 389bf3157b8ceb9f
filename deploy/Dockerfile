# demservice: dem-server, dem-worker and demctl in one image (Debian 12).
#   docker build -f deploy/Dockerfile -t demservice:latest .
#   docker run --rm -p 50051:50051 -p 8080:8080 -v demservice-data:/var/lib/demservice demservice:latest \
#     dem-server --listen 0.0.0.0:50051 --http 0.0.0.0:8080 --db /var/lib/demservice/demservice.db --allow-unauthenticated
#   docker run --rm demservice:latest dem-worker --server HOST:50051 --threads 4
# Stage 1 builds with the project's own bootstrap (the same packages as CI); stage 2 keeps only the
# binaries and their runtime libraries.
FROM debian:12 AS build
WORKDIR /src
COPY . .
RUN deploy/bootstrap.sh \
 && cmake -S . -B /build -DCMAKE_BUILD_TYPE=Release -DDEM_NATIVE=OFF \
 && cmake --build /build -j"$(nproc)" --target dem-server dem-worker demctl

FROM debian:12-slim
RUN apt-get update \
 && apt-get install -y --no-install-recommends libgrpc++1.51 libprotobuf32 libsqlite3-0 libgomp1 libcpp-httplib0.11 ca-certificates \
 && rm -rf /var/lib/apt/lists/* \
 && groupadd --system --gid 10001 demservice \
 && useradd --system --uid 10001 --gid demservice --home-dir /var/lib/demservice --create-home demservice
COPY --from=build /build/server/dem-server /build/worker/dem-worker /build/client/demctl /usr/local/bin/
COPY README.md /usr/local/share/doc/demservice/README.md
USER demservice
WORKDIR /var/lib/demservice
VOLUME ["/var/lib/demservice"]
EXPOSE 50051 8080
CMD ["dem-server", "--listen", "0.0.0.0:50051", "--http", "0.0.0.0:8080", "--db", "/var/lib/demservice/demservice.db", "--tokens", "/etc/demservice/tokens"]
