include(GoogleTest)

# One executable per area of the engine; every TEST becomes its own CTest case.
function(dem_add_test name)
  add_executable(${name} ${ARGN})
  target_link_libraries(${name} PRIVATE demcore GTest::gtest GTest::gtest_main)
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 600)
endfunction()

dem_add_test(test_element_template test_element_template.cpp)
dem_add_test(test_contact_law test_contact_law.cpp)
dem_add_test(test_dynamics test_dynamics.cpp)
dem_add_test(test_system test_system.cpp)
dem_add_test(test_neighbor_list test_neighbor_list.cpp)
dem_add_test(test_walls test_walls.cpp)
dem_add_test(test_sample_preparation test_sample_preparation.cpp)
dem_add_test(test_triaxial_analysis test_triaxial_analysis.cpp)
dem_add_test(test_triaxial_test test_triaxial_test.cpp)

# demctl, run as a subprocess (DEMCTL_PATH), plus the client library's in-process pieces.
add_executable(test_demctl test_demctl.cpp)
target_link_libraries(test_demctl PRIVATE demctl_client GTest::gtest GTest::gtest_main)
target_compile_definitions(test_demctl PRIVATE DEMCTL_PATH="$<TARGET_FILE:demctl>")
add_dependencies(test_demctl demctl)
gtest_discover_tests(test_demctl DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 600)

# Whole jobs through dem::run_job and their record (result.json, samples.csv).
dem_add_test(test_triaxial_job test_triaxial_job.cpp)
target_link_libraries(test_triaxial_job PRIVATE demjob)
