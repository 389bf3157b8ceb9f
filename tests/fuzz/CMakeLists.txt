# libFuzzer targets over request validation and job-spec decoding (issue 6). Built only with
# -DDEM_FUZZ=ON and clang (libFuzzer, ASan, UBSan), in a build folder of their own:
#   cmake -S . -B build-fuzz -DDEM_FUZZ=ON -DCMAKE_CXX_COMPILER=clang++ -DCMAKE_BUILD_TYPE=RelWithDebInfo -DDEM_NATIVE=OFF
#   cmake --build build-fuzz --target fuzz_submission fuzz_packing fuzz_worker_upload fuzz_experiment
# Runs: see README ("Fuzzing") and deploy/test.sh.
if(NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
  message(FATAL_ERROR "DEM_FUZZ needs clang (libFuzzer): configure with -DCMAKE_CXX_COMPILER=clang++")
endif()

set(DEM_FUZZ_SANITIZERS -fsanitize=address,undefined -fno-sanitize-recover=undefined -fno-omit-frame-pointer -g)
# Everything the targets run is instrumented (coverage + sanitizers); the targets link libFuzzer's main.
foreach(lib demcore demproto)
  target_compile_options(${lib} PRIVATE ${DEM_FUZZ_SANITIZERS} -fsanitize=fuzzer-no-link)
endforeach()

function(dem_add_fuzzer name)
  add_executable(${name} ${ARGN})
  target_compile_options(${name} PRIVATE ${DEM_FUZZ_SANITIZERS} -fsanitize=fuzzer)
  target_link_options(${name} PRIVATE ${DEM_FUZZ_SANITIZERS} -fsanitize=fuzzer)
endfunction()

# server/submission.cpp on its own (not demserver: no SQLite or services needed).
dem_add_fuzzer(fuzz_submission fuzz_submission.cpp ${PROJECT_SOURCE_DIR}/server/submission.cpp)
target_include_directories(fuzz_submission PRIVATE ${PROJECT_SOURCE_DIR}/server)
target_link_libraries(fuzz_submission PRIVATE demproto demcore)

dem_add_fuzzer(fuzz_packing fuzz_packing.cpp)
target_link_libraries(fuzz_packing PRIVATE demcore)

# A worker's uploads (Complete, Report), checked by submission.cpp as the server checks them.
dem_add_fuzzer(fuzz_worker_upload fuzz_worker_upload.cpp ${PROJECT_SOURCE_DIR}/server/submission.cpp)
target_include_directories(fuzz_worker_upload PRIVATE ${PROJECT_SOURCE_DIR}/server)
target_link_libraries(fuzz_worker_upload PRIVATE demproto demcore)

# ImportExperiment and StartCampaign's checks (campaign.cpp, which also holds the campaign driver
# and so needs the store: linked, SQLite and all, though the target never opens a database).
find_package(SQLite3 REQUIRED)
find_package(nlohmann_json 3.2 REQUIRED)
find_package(Threads REQUIRED)
dem_add_fuzzer(fuzz_experiment fuzz_experiment.cpp ${PROJECT_SOURCE_DIR}/server/campaign.cpp
  ${DEM_STORE_SOURCES} ${PROJECT_SOURCE_DIR}/server/bounds_key.cpp ${PROJECT_SOURCE_DIR}/server/submission.cpp)
target_include_directories(fuzz_experiment PRIVATE ${PROJECT_SOURCE_DIR}/server)
target_link_libraries(fuzz_experiment PRIVATE demproto demcore SQLite::SQLite3 nlohmann_json::nlohmann_json Threads::Threads)
