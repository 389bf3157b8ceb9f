# client/: demctl, the command-line client (CLI11). `demctl run ...` runs jobs in-process on core/;
# the service commands (submit, watch, jobs, show, cancel, results, sweep, plot, ...) talk to dem-server (gRPC).
find_package(CLI11 REQUIRED)
find_package(gRPC CONFIG REQUIRED)

# The expansion of a sweep's lists into its jobs (sweep_expand.hpp): demctl sweep's, and the
# dashboard's (dem-server's POST /api/sweeps expands the browser's lists with it): one rule for both.
add_library(demsweep STATIC sweep_expand.cpp)
target_include_directories(demsweep PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(demsweep PUBLIC demjob demcli)

# The commands (one file each, NAME_command.cpp: options, CLI11 registration, run; command.hpp) and
# what they share: a library so tests can link it. demctl.cpp registers the commands.
add_library(demctl_client STATIC
  command_line.cpp
  cli_support.cpp
  job_flags.cpp
  job_commands.cpp
  server_address.cpp
  service_client.cpp
  service_command.cpp
  result_json.cpp
  file_write.cpp
  snapshot_files.cpp
  progress.cpp
  listing.cpp
  svg_plot.cpp
  campaign_listing.cpp
  campaign_report.cpp
  run_command.cpp
  submit_command.cpp
  watch_command.cpp
  jobs_command.cpp
  show_command.cpp
  cancel_command.cpp
  results_command.cpp
  sweep_command.cpp
  plot_command.cpp
  experiment_command.cpp
  calibrate_command.cpp
  campaign_command.cpp
  predict_command.cpp)
target_include_directories(demctl_client PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(demctl_client PUBLIC demsweep demjob demproto demcli gRPC::grpc++)

add_executable(demctl demctl.cpp)
target_link_libraries(demctl PRIVATE demctl_client)

# The Python client (client/python/demservice): its gRPC stubs, generated into the build tree.
add_subdirectory(python)
