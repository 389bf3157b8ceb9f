# An example Prometheus configuration scraping dem-server's /metrics (dem-server --http HOST:PORT).
# /metrics needs a token with the read role when dem-server has --tokens: put one line
#   prometheus read TOKEN            (TOKEN: openssl rand -hex 32)
# in dem-server's token file and TOKEN alone in the credentials_file below, readable by Prometheus
# only (chown prometheus: /etc/prometheus/demservice.token; chmod 600). Without --tokens no token is
# needed (then drop `authorization`), but such a dashboard listens on loopback only.
global:
  scrape_interval: 15s
  evaluation_interval: 15s
scrape_configs:
  - job_name: demservice
    metrics_path: /metrics
    scheme: http                  # https when dem-server has --tls-cert/--tls-key (then tls_config: {ca_file: ...})
    authorization:
      type: Bearer
      credentials_file: /etc/prometheus/demservice.token
    static_configs:
      - targets: ["127.0.0.1:8080"]   # dem-server's --http address (deploy/systemd: 127.0.0.1:8080)
