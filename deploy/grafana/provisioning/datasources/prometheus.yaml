# An example Grafana datasource (/etc/grafana/provisioning/datasources/): the Prometheus that scrapes
# dem-server (deploy/grafana/prometheus.yml). Skip it if Grafana has a Prometheus datasource already:
# the dashboard's "Prometheus" variable picks any Prometheus datasource; this uid is its default.
apiVersion: 1
datasources:
  - name: Prometheus
    uid: demservice-prometheus
    type: prometheus
    access: proxy
    url: http://127.0.0.1:9090
    isDefault: false
    editable: false
    jsonData:
      timeInterval: 15s   # the scrape interval of deploy/grafana/prometheus.yml ($__rate_interval uses it)
