# core/: the DEM engine as a plain library (no service dependencies).
add_library(demcore
  src/element_template.cpp
  src/material.cpp
  src/neighbor_list.cpp
  src/packing_io.cpp
  src/placement.cpp
  src/sample_preparation.cpp
  src/simulation.cpp
  src/triaxial_test.cpp
  src/triaxial_analysis.cpp
  src/walls.cpp
)
target_include_directories(demcore PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(demcore PUBLIC Eigen3::Eigen OpenMP::OpenMP_CXX)
target_compile_definitions(demcore PUBLIC DEM_VERSION="${PROJECT_VERSION}")
