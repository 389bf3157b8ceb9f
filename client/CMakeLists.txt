# client/: demctl, the command-line client (CLI11). `demctl run ...` runs jobs in-process on core/.
find_package(CLI11 REQUIRED)

# Flag parsing and validation, result files, the progress line: a library so tests can link it.
add_library(demctl_client STATIC job_flags.cpp run_options.cpp result_json.cpp progress.cpp)
target_include_directories(demctl_client PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(demctl_client PUBLIC demjob CLI11::CLI11)

add_executable(demctl demctl.cpp)
target_link_libraries(demctl PRIVATE demctl_client)
