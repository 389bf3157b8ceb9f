cmake_minimum_required(VERSION 3.25)
project(demservice VERSION 0.1.0 LANGUAGES CXX)

# Release with -O3 unless the caller asks otherwise: DEM runs are hours of hot loops.
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()
set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_CXX_FLAGS_RELEASE "-O3 -DNDEBUG")
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)

# No -ffast-math: bit-identical results across thread counts rely on strict IEEE ordering. Without
# errno from sqrt the contact law's loop can run several pairs per instruction (omp simd).
# No FMA contraction, so that builds with and without -march=native agree (seen on the reference
# packings: equal contact counts and wall stresses after 300 steps).
add_compile_options(-Wall -Wextra -Wpedantic -fno-math-errno -ffp-contract=off)
# The contact-law loop is built for every x86-64 level and picked at run time (core/CMakeLists.txt,
# dem/simd_target.hpp). DEM_NATIVE=ON (still the default) builds the rest for the build machine's CPU:
# such binaries may die with SIGILL on an older CPU; OFF gives one portable binary (the Docker image).
# Not yet OFF by default: CalibrationDem.SyntheticExperimentIsCalibratedBackToItsParameters, whose
# one-sample-per-candidate calibration is sensitive to the last bits of the trajectory, misses its
# tolerance in an OFF build (the rest of the code rounds differently there, e.g. Eigen's vector paths).
option(DEM_NATIVE "Build everything but the dispatched loop for the building machine's CPU (-march=native)" ON)
if(DEM_NATIVE)
  add_compile_options(-march=native)
endif()

find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(OpenMP REQUIRED)

add_subdirectory(core)
add_subdirectory(proto)
add_subdirectory(server)
add_subdirectory(worker)
add_subdirectory(client)

include(CTest)
if(BUILD_TESTING)
  find_package(GTest REQUIRED)
  add_subdirectory(tests)
endif()
add_subdirectory(bench)
