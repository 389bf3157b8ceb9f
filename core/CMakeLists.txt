# core/: the DEM engine and its protocols as a plain library (no service dependencies).
add_library(demcore
  src/calibration.cpp
  src/checkpoint.cpp
  src/element_template.cpp
  src/experiment_csv.cpp
  src/job.cpp
  src/material.cpp
  src/neighbor_list.cpp
  src/packing_io.cpp
  src/placement.cpp
  src/sample_preparation.cpp
  src/simulation.cpp
  src/triaxial_test.cpp
  src/triaxial_analysis.cpp
  src/vtk_snapshot.cpp
  src/walls.cpp
)
target_include_directories(demcore PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(demcore PUBLIC Eigen3::Eigen OpenMP::OpenMP_CXX)
target_compile_definitions(demcore PUBLIC DEM_VERSION="${PROJECT_VERSION}")

# The record of a job (result.json, samples.csv), shared by demctl and dem-worker.
find_package(nlohmann_json 3.2 REQUIRED)
add_library(demjob src/job_report.cpp)
target_link_libraries(demjob PUBLIC demcore nlohmann_json::nlohmann_json)
