include(GoogleTest)

# One executable per area of the engine; every TEST becomes its own CTest case, bounded by TIMEOUT
# seconds (default 600).
function(dem_add_test name)
  cmake_parse_arguments(ARG "" "TIMEOUT" "" ${ARGN})
  if(NOT ARG_TIMEOUT)
    set(ARG_TIMEOUT 600)
  endif()
  add_executable(${name} ${ARG_UNPARSED_ARGUMENTS})
  target_link_libraries(${name} PRIVATE demcore GTest::gtest GTest::gtest_main)
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT ${ARG_TIMEOUT})
endfunction()

dem_add_test(test_element_template test_element_template.cpp)
dem_add_test(test_contact_law test_contact_law.cpp)
dem_add_test(test_dynamics test_dynamics.cpp)
dem_add_test(test_system test_system.cpp)
dem_add_test(test_neighbor_list test_neighbor_list.cpp)
dem_add_test(test_thread_team test_thread_team.cpp)
dem_add_test(test_walls test_walls.cpp)
dem_add_test(test_fire_relaxation test_fire_relaxation.cpp)
dem_add_test(test_sample_preparation test_sample_preparation.cpp)
dem_add_test(test_stall_watch test_stall_watch.cpp TIMEOUT 300)
dem_add_test(test_triaxial_analysis test_triaxial_analysis.cpp)
dem_add_test(test_triaxial_shear test_triaxial_shear.cpp)
# VTK snapshots; the last test runs VTK's reader (Debian's python3-vtk9, deploy/bootstrap.sh).
dem_add_test(test_vtk_snapshot test_vtk_snapshot.cpp)

# demctl, run as a subprocess (DEMCTL_PATH), plus the client library's in-process pieces.
add_executable(test_demctl test_demctl.cpp)
target_link_libraries(test_demctl PRIVATE demctl_client GTest::gtest GTest::gtest_main)
target_compile_definitions(test_demctl PRIVATE DEMCTL_PATH="$<TARGET_FILE:demctl>")
add_dependencies(test_demctl demctl)
gtest_discover_tests(test_demctl DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 600)

# server/: the SQLite store and the services, in-process (temp files, no network).
add_executable(test_server_store test_server_store.cpp)
target_link_libraries(test_server_store PRIVATE demserver GTest::gtest GTest::gtest_main)
gtest_discover_tests(test_server_store DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 120)

add_executable(test_log_limiter test_log_limiter.cpp)
target_link_libraries(test_log_limiter PRIVATE demserver GTest::gtest GTest::gtest_main)
gtest_discover_tests(test_log_limiter DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 60)

# dem-worker: flags, backoff, event conversion (no server); then the lease loop and job runner
# against an in-process fake WorkerService (one small triaxial job: some 30 s on one thread).
add_executable(test_worker_options test_worker_options.cpp)
target_link_libraries(test_worker_options PRIVATE demworker GTest::gtest GTest::gtest_main)
gtest_discover_tests(test_worker_options DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 60)
add_executable(test_worker_service test_worker_service.cpp)
target_link_libraries(test_worker_service PRIVATE demworker GTest::gtest GTest::gtest_main)
gtest_discover_tests(test_worker_service DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 600)

# Whole jobs through dem::run_job and their record (result.json, samples.csv).
dem_add_test(test_triaxial_job test_triaxial_job.cpp)
target_link_libraries(test_triaxial_job PRIVATE demjob)

# The service end to end: dem-server, two dem-workers and demctl as real processes on loopback
# (tests/process_support.hpp: every process killed and reaped, every wait bounded).
add_executable(test_service test_service.cpp)
target_link_libraries(test_service PRIVATE demctl_client GTest::gtest GTest::gtest_main)
target_compile_definitions(test_service PRIVATE DEMCTL_PATH="$<TARGET_FILE:demctl>"
  DEM_SERVER_PATH="$<TARGET_FILE:dem-server>" DEM_WORKER_PATH="$<TARGET_FILE:dem-worker>")
add_dependencies(test_service demctl dem-server dem-worker)
gtest_discover_tests(test_service DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 900)

# VTK snapshots through dem-server, a dem-worker and demctl as real processes (service_fixture.hpp).
add_executable(test_snapshot_service test_snapshot_service.cpp)
target_link_libraries(test_snapshot_service PRIVATE demctl_client GTest::gtest GTest::gtest_main)
target_compile_definitions(test_snapshot_service PRIVATE DEMCTL_PATH="$<TARGET_FILE:demctl>"
  DEM_SERVER_PATH="$<TARGET_FILE:dem-server>" DEM_WORKER_PATH="$<TARGET_FILE:dem-worker>")
add_dependencies(test_snapshot_service demctl dem-server dem-worker)
gtest_discover_tests(test_snapshot_service DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 600)

# Hostile inputs (issue 6): a table of bad job specs through validate_submission, demctl's flag
# validation, and a real dem-server that must answer INVALID_ARGUMENT and store nothing.
add_executable(test_hostile_inputs test_hostile_inputs.cpp)
target_link_libraries(test_hostile_inputs PRIVATE demserver demctl_client GTest::gtest GTest::gtest_main)
target_compile_definitions(test_hostile_inputs PRIVATE DEM_SERVER_PATH="$<TARGET_FILE:dem-server>")
add_dependencies(test_hostile_inputs dem-server)
gtest_discover_tests(test_hostile_inputs TEST_PREFIX "hostile." DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 300)

# libFuzzer targets (tests/fuzz, clang only): -DDEM_FUZZ=ON -DCMAKE_CXX_COMPILER=clang++.
option(DEM_FUZZ "Build the libFuzzer targets in tests/fuzz (clang, ASan, UBSan)" OFF)
if(DEM_FUZZ)
  add_subdirectory(fuzz)
endif()

# Faults with real processes: SIGKILL of a worker and of the server, SIGTERM hand-back, random kills
# under load with PRAGMA integrity_check after each (the fixture is tests/service_fixture.hpp).
find_package(SQLite3 REQUIRED)
add_executable(test_faults test_faults.cpp)
target_link_libraries(test_faults PRIVATE demctl_client GTest::gtest GTest::gtest_main SQLite::SQLite3)
target_compile_definitions(test_faults PRIVATE DEMCTL_PATH="$<TARGET_FILE:demctl>"
  DEM_SERVER_PATH="$<TARGET_FILE:dem-server>" DEM_WORKER_PATH="$<TARGET_FILE:dem-worker>")
add_dependencies(test_faults demctl dem-server dem-worker)
gtest_discover_tests(test_faults DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 900)

# Security (issue 6): the token file and role table in-process, then dem-server, dem-worker and
# demctl as real processes on loopback: every RPC x every kind of caller, TLS and mutual TLS
# (certificates made with the openssl CLI), the non-loopback rule, no token in any log.
add_executable(test_auth test_auth.cpp)
target_link_libraries(test_auth PRIVATE demserver GTest::gtest GTest::gtest_main)
target_compile_definitions(test_auth PRIVATE DEMCTL_PATH="$<TARGET_FILE:demctl>"
  DEM_SERVER_PATH="$<TARGET_FILE:dem-server>" DEM_WORKER_PATH="$<TARGET_FILE:dem-worker>"
  DEM_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
add_dependencies(test_auth demctl dem-server dem-worker)
gtest_discover_tests(test_auth DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 600)

# Slurm (issue 22): tests/slurm_cluster_test.py starts a one-node Slurm cluster on this machine
# (munged, slurmctld, slurmd, a slurm.conf of its own; as root), a dem-server with tokens, and
# deploy/slurm/dem-workers.sbatch as an array of two workers: a sweep on them, scancel of the task
# running a job hands it back, the other task finishes it with the samples of `demctl run`. Bounded
# to 600 s inside; fails, never skips, without slurm-wlm and munge (deploy/bootstrap.sh).
add_test(NAME slurm_cluster COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/slurm_cluster_test.py
  $<TARGET_FILE:dem-server> $<TARGET_FILE:dem-worker> $<TARGET_FILE:demctl>)
set_tests_properties(slurm_cluster PROPERTIES TIMEOUT 900)

# Checkpoints of jobs and simulations, resumed bit-identically (issue 6).
dem_add_test(test_checkpoint test_checkpoint.cpp)

# Issue 7: experimental curves (CSV import, units, signs, macro parameters) and the calibration
# planner (the paper's four-step search, against analytic models and, small, against the DEM itself).
dem_add_test(test_experiment_csv test_experiment_csv.cpp)
# CalibrationDem's synthetic calibration runs DEM triaxial tests: 335-452 s on the 2-core VM under
# ctest -j2, and over 600 s when the machine is also busy; 1200 s bounds it with room for that.
dem_add_test(test_calibration test_calibration.cpp TIMEOUT 1200)
# Issue 21 part 5: the early-stop rule of calibration candidates and the planner's use of it.
dem_add_test(test_early_stop test_early_stop.cpp)
# Issue 21 part 6: several experiments at once (analytic models at two sigma3) and the single-
# experiment replay pinned bit for bit.
dem_add_test(test_calibration_experiments test_calibration_experiments.cpp)

# demctl's calibration pieces in-process (issue 7): the SVG plot writer, the campaign report files,
# calibrate's flags and predict's jobs (no server).
add_executable(test_campaign_report test_campaign_report.cpp)
target_link_libraries(test_campaign_report PRIVATE demctl_client GTest::gtest GTest::gtest_main)
gtest_discover_tests(test_campaign_report DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 120)

# Experiments and campaigns through the service (issue 7): dem-server and dem-workers as real
# processes, real gRPC; the campaign checked against the same campaign run in-process.
find_package(nlohmann_json 3.2 REQUIRED)
add_executable(test_campaign_service test_campaign_service.cpp)
target_link_libraries(test_campaign_service PRIVATE demproto nlohmann_json::nlohmann_json GTest::gtest GTest::gtest_main)
target_compile_definitions(test_campaign_service PRIVATE DEMCTL_PATH="$<TARGET_FILE:demctl>"
  DEM_SERVER_PATH="$<TARGET_FILE:dem-server>" DEM_WORKER_PATH="$<TARGET_FILE:dem-worker>")
add_dependencies(test_campaign_service demctl dem-server dem-worker)
gtest_discover_tests(test_campaign_service DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 900)
add_executable(test_campaign_store test_campaign_store.cpp)
target_link_libraries(test_campaign_store PRIVATE demserver GTest::gtest GTest::gtest_main)
gtest_discover_tests(test_campaign_store DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 300)

# `demctl plot` and `demctl sweep list` (issue: plots): the legend of what differs, the figure (SVG on
# client/svg_plot, PNG with rsvg-convert) in-process; then dem-server, a dem-worker and demctl as real
# processes: two small triaxial jobs plotted as SVG and PNG, a running job, run folders without a
# server, the errors' exit codes, and --format json of every listing command.
add_executable(test_plot test_plot.cpp)
target_link_libraries(test_plot PRIVATE demctl_client GTest::gtest GTest::gtest_main)
target_compile_definitions(test_plot PRIVATE DEMCTL_PATH="$<TARGET_FILE:demctl>"
  DEM_SERVER_PATH="$<TARGET_FILE:dem-server>" DEM_WORKER_PATH="$<TARGET_FILE:dem-worker>")
add_dependencies(test_plot demctl dem-server dem-worker)
gtest_discover_tests(test_plot DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 300)

# The dashboard and /metrics (server/http_dashboard.hpp): worker rates, the metrics text and --http
# in-process; then dem-server and dem-worker as real processes read over HTTP (httplib::Client) and
# compared with gRPC; the page driven in headless Chromium by tests/dashboard_browser.py (fails,
# never skips, without chromium and python3-websocket: deploy/bootstrap.sh installs them).
add_executable(test_dashboard test_dashboard.cpp)
target_link_libraries(test_dashboard PRIVATE demserver PkgConfig::HTTPLIB nlohmann_json::nlohmann_json GTest::gtest
  GTest::gtest_main)
target_compile_definitions(test_dashboard PRIVATE DEMCTL_PATH="$<TARGET_FILE:demctl>"
  DEM_SERVER_PATH="$<TARGET_FILE:dem-server>" DEM_WORKER_PATH="$<TARGET_FILE:dem-worker>"
  DASHBOARD_BROWSER_SCRIPT="${CMAKE_CURRENT_SOURCE_DIR}/dashboard_browser.py")
add_dependencies(test_dashboard demctl dem-server dem-worker)
gtest_discover_tests(test_dashboard DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 600)

# The Grafana dashboard (deploy/grafana/): its JSON and provisioning YAML parse, and every metric and
# label its PromQL queries is one that a real dem-server's /metrics exports (scraped with a token
# while a dem-worker runs a job); every exported family has a panel. Debian's python3 with
# python3-yaml (deploy/bootstrap.sh).
add_test(NAME grafana_dashboard COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/grafana_dashboard_test.py
  --dem-server $<TARGET_FILE:dem-server> --dem-worker $<TARGET_FILE:dem-worker> --demctl $<TARGET_FILE:demctl>
  --grafana-dir ${PROJECT_SOURCE_DIR}/deploy/grafana)
set_tests_properties(grafana_dashboard PROPERTIES TIMEOUT 300)

# The Python client (client/python/demservice, issue 22): pytest against a real dem-server and
# dem-worker started by the tests (client/python/tests/conftest.py), with the generated stubs of
# client/python/CMakeLists.txt. Needs Debian's python3-grpcio, python3-pandas and python3-pytest
# (deploy/bootstrap.sh); fails, never skips, without them.
add_test(NAME python.demservice
  COMMAND ${DEM_PYTHON3} -m pytest -q -p no:cacheprovider ${PROJECT_SOURCE_DIR}/client/python/tests)
set_tests_properties(python.demservice PROPERTIES TIMEOUT 600
  ENVIRONMENT "PYTHONPATH=${DEM_PYTHON_STUBS_DIR}:${PROJECT_SOURCE_DIR}/client/python;DEM_SERVER_PATH=$<TARGET_FILE:dem-server>;DEM_WORKER_PATH=$<TARGET_FILE:dem-worker>;DEMCTL_PATH=$<TARGET_FILE:demctl>;PYTHONDONTWRITEBYTECODE=1")
