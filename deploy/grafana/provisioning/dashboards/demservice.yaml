# Grafana dashboard provisioning (Grafana reads every file of /etc/grafana/provisioning/dashboards/
# at start): load the demservice dashboard from a folder on disk.
#   install -D -m 644 deploy/grafana/demservice-dashboard.json /var/lib/grafana/dashboards/demservice/demservice-dashboard.json
#   install -D -m 644 deploy/grafana/provisioning/dashboards/demservice.yaml /etc/grafana/provisioning/dashboards/demservice.yaml
# Grafana rereads the folder every updateIntervalSeconds; edits made in the UI cannot be saved over
# a provisioned dashboard (allowUiUpdates: false): change the JSON file instead.
apiVersion: 1
providers:
  - name: demservice
    orgId: 1
    folder: demservice
    type: file
    disableDeletion: false
    allowUiUpdates: false
    updateIntervalSeconds: 60
    options:
      path: /var/lib/grafana/dashboards/demservice
      foldersFromFilesStructure: false
