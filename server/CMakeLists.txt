# server/: dem-server (gRPC JobService + WorkerService over a durable SQLite queue, and the HTTP
# dashboard with /metrics).
find_package(SQLite3 REQUIRED)
find_package(CLI11 REQUIRED)
find_package(Threads REQUIRED)
find_package(PkgConfig REQUIRED)
find_package(nlohmann_json 3.2 REQUIRED)
# GLOBAL: the dashboard tests (tests/) talk to it with httplib::Client.
pkg_check_modules(HTTPLIB REQUIRED IMPORTED_TARGET GLOBAL cpp-httplib)

# The dashboard page (dashboard/) as string literals compiled into dem-server.
set(dashboard_files ${CMAKE_CURRENT_SOURCE_DIR}/dashboard/index.html ${CMAKE_CURRENT_SOURCE_DIR}/dashboard/app.js
  ${CMAKE_CURRENT_SOURCE_DIR}/dashboard/style.css)
set(dashboard_assets ${CMAKE_CURRENT_BINARY_DIR}/dashboard_assets.cpp)
add_custom_command(OUTPUT ${dashboard_assets}
  COMMAND ${CMAKE_COMMAND} -DSRC=${CMAKE_CURRENT_SOURCE_DIR}/dashboard -DOUT=${dashboard_assets}
          -P ${CMAKE_CURRENT_SOURCE_DIR}/dashboard/embed.cmake
  DEPENDS ${dashboard_files} ${CMAKE_CURRENT_SOURCE_DIR}/dashboard/embed.cmake
  COMMENT "Embedding the dashboard page")

# The store's sources (store.hpp), also built into the campaign fuzz target (tests/fuzz).
set(DEM_STORE_SOURCES sqlite_db.cpp store_schema.cpp store_rows.cpp store.cpp store_queries.cpp store_jobs.cpp
  store_leases.cpp store_blobs.cpp store_campaigns.cpp store_backup.cpp)
list(TRANSFORM DEM_STORE_SOURCES PREPEND ${CMAKE_CURRENT_SOURCE_DIR}/)
set(DEM_STORE_SOURCES ${DEM_STORE_SOURCES} PARENT_SCOPE)

# Everything but main(): a library so tests can drive the store and the services in-process.
add_library(demserver STATIC
  auth.cpp
  decode_error.cpp
  log_limiter.cpp
  bounds_key.cpp
  campaign.cpp
  submission.cpp
  sample_hub.cpp
  ${DEM_STORE_SOURCES}
  job_views.cpp
  job_service.cpp
  worker_rates.cpp
  worker_service.cpp
  listen_address.cpp
  metrics.cpp
  http_dashboard.cpp
  ${dashboard_assets})
target_include_directories(demserver PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(demserver PUBLIC demproto SQLite::SQLite3 Threads::Threads PRIVATE PkgConfig::HTTPLIB
  nlohmann_json::nlohmann_json demsweep)

add_executable(dem-server main.cpp)
target_link_libraries(dem-server PRIVATE demserver CLI11::CLI11)
