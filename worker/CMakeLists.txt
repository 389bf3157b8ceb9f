# worker/: dem-worker (leases jobs, runs core/, streams samples).
