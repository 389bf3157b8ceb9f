# server/: dem-server (gRPC JobService + WorkerService over a durable SQLite queue).
find_package(SQLite3 REQUIRED)
find_package(CLI11 REQUIRED)
find_package(Threads REQUIRED)

# Everything but main(): a library so tests can drive the store and the services in-process.
add_library(demserver STATIC
  auth.cpp
  bounds_key.cpp
  campaign.cpp
  submission.cpp
  sample_hub.cpp
  store.cpp
  job_service.cpp
  worker_service.cpp)
target_include_directories(demserver PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(demserver PUBLIC demproto SQLite::SQLite3 Threads::Threads)

add_executable(dem-server main.cpp)
target_link_libraries(dem-server PRIVATE demserver CLI11::CLI11)
