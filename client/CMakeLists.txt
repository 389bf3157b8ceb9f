# client/: demctl, the command-line client (CLI11). `demctl run ...` runs jobs in-process on core/;
# the service commands (submit, watch, jobs, show, cancel, results, sweep, plot, ...) talk to dem-server (gRPC).
find_package(CLI11 REQUIRED)
find_package(gRPC CONFIG REQUIRED)

# Flag parsing and validation, result files, the progress line, the service commands: a library so
# tests can link it.
add_library(demctl_client STATIC
  job_flags.cpp
  cli_support.cpp
  run_options.cpp
  result_json.cpp
  file_write.cpp
  snapshot_files.cpp
  progress.cpp
  server_address.cpp
  sweep_expand.cpp
  service_options.cpp
  service_client.cpp
  listing.cpp
  watch_command.cpp
  submit_command.cpp
  results_command.cpp
  cancel_command.cpp
  svg_plot.cpp
  plot_command.cpp
  experiment_command.cpp
  campaign_command.cpp
  campaign_report.cpp
  service_main.cpp)
target_include_directories(demctl_client PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(demctl_client PUBLIC demjob demproto CLI11::CLI11 gRPC::grpc++)

add_executable(demctl demctl.cpp)
target_link_libraries(demctl PRIVATE demctl_client)
