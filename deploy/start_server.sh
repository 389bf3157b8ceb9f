#!/usr/bin/env bash
# Sourced by deploy/quickstart.sh and bench/paper_scale.sh (not run): start_dem_server SERVER_BIN DIR
# starts dem-server on ephemeral loopback ports with its database in DIR/demservice.db, waits for it to
# name its ports, and sets dem_server_pid, dem_server_address (HOST:PORT) and dem_server_dashboard
# (its URL); it returns 1, naming DIR/server.log, when the server does not come up within 10 s.
start_dem_server() {
  local bin=$1 dir=$2
  "$bin" --listen 127.0.0.1:0 --http 127.0.0.1:0 --db "$dir/demservice.db" > "$dir/server.out" 2> "$dir/server.log" &
  dem_server_pid=$!
  for _ in $(seq 100); do
    grep -q "dashboard on" "$dir/server.out" 2>/dev/null && break
    sleep 0.1
  done
  dem_server_address=$(sed -n 's/^dem-server listening on //p' "$dir/server.out" | head -1)
  dem_server_dashboard=$(sed -n 's/^dem-server dashboard on //p' "$dir/server.out" | head -1)
  if [[ -z $dem_server_address ]]; then
    echo "the server did not start; see $dir/server.log" >&2
    return 1
  fi
  export dem_server_pid dem_server_address dem_server_dashboard
}
