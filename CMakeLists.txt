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
# No FMA contraction, so that the dispatched vector targets agree bit for bit.
add_compile_options(-Wall -Wextra -Wpedantic -fno-math-errno -ffp-contract=off)
# The contact-law loop is built for every x86-64 level and picked at run time (core/CMakeLists.txt,
# dem/simd_target.hpp); the rest is built for the x86-64 baseline, so the default build is one
# portable binary whose results do not depend on the CPU (Eigen uses the baseline's SSE2 everywhere).
# DEM_NATIVE=ON adds -march=native to the rest: a binary that may die with SIGILL on an older CPU than
# the one that built it, and whose results differ in the last bits from the portable one (other Eigen
# paths; Eigen scalar everywhere was tried and did not make them agree, README section 8).
option(DEM_NATIVE "Build everything but the dispatched loop for the building machine's CPU (-march=native)" OFF)
if(DEM_NATIVE)
  add_compile_options(-march=native)
endif()

find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(OpenMP REQUIRED)

add_subdirectory(core)
add_subdirectory(cli)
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
