# Benchmarks print figures; they are not tests and do not gate CI.
find_package(CLI11 REQUIRED)
add_executable(dem-bench dem_bench.cpp)
target_link_libraries(dem-bench PRIVATE demcore CLI11::CLI11)

# Submit throughput and watch fan-out latency of dem-server on loopback (starts its own server).
add_executable(dem-service-bench service_bench.cpp)
target_link_libraries(dem-service-bench PRIVATE demproto CLI11::CLI11)
