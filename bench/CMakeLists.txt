# Benchmarks print figures; they are not tests and do not gate CI.
find_package(CLI11 REQUIRED)
add_executable(dem-bench dem_bench.cpp)
target_link_libraries(dem-bench PRIVATE demcore CLI11::CLI11)

# Submit throughput and watch fan-out latency of dem-server on loopback (starts its own server).
add_executable(dem-service-bench service_bench.cpp)
target_link_libraries(dem-service-bench PRIVATE demproto CLI11::CLI11)

# Load and faults on loopback (issue 6): 2 dem-workers, SIGKILL of a worker and of the server during
# 2,000 submits; jobs accepted / finished, samples lost (must be 0), submit latency. Needs the
# dem-server and dem-worker binaries (by default from this build tree).
add_executable(dem-fault-load-bench fault_load_bench.cpp)
target_link_libraries(dem-fault-load-bench PRIVATE demproto CLI11::CLI11)

# The shear's curve against its time step (issue 18): one prepared sample sheared at several time
# step safeties (README, "The shear's time step").
add_executable(dem-shear-time-step shear_time_step.cpp)
target_link_libraries(dem-shear-time-step PRIVATE demcore CLI11::CLI11)

# A finished calibration campaign (demctl campaign show --format json) replayed under another planner
# revision, without a DEM run: the intervals a later revision gives the same candidates (issue 21).
find_package(nlohmann_json 3.2 REQUIRED)
add_executable(dem-calibration-replay calibration_replay.cpp)
target_link_libraries(dem-calibration-replay PRIVATE demcore CLI11::CLI11 nlohmann_json::nlohmann_json)
