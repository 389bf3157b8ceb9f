# worker/: dem-worker, a stateless process that leases jobs from dem-server (WorkerService), runs them
# on core/ (dem::run_job) and streams samples, progress and heartbeats back on the Report stream.
# The pieces are the library demworker so that tests can link them; main.cpp only wires them up.
find_package(gRPC CONFIG REQUIRED)
find_package(Threads REQUIRED)

add_library(demworker STATIC
  backoff.cpp
  checkpoint_uploader.cpp
  job_runner.cpp
  lease_loop.cpp
  log.cpp
  report_stream.cpp
  stop.cpp
  worker_options.cpp
)
target_include_directories(demworker PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(demworker PUBLIC demproto demjob demcli gRPC::grpc++ Threads::Threads)

add_executable(dem-worker main.cpp)
target_link_libraries(dem-worker PRIVATE demworker)
