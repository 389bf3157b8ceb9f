# core/: the DEM engine and its protocols as a plain library (no service dependencies).
add_library(demcore
  src/calibration.cpp
  src/checkpoint.cpp
  src/early_stop.cpp
  src/element_template.cpp
  src/experiment_csv.cpp
  src/fire_relaxation.cpp
  src/input_error.cpp
  src/job.cpp
  src/material.cpp
  src/near_list.cpp
  src/neighbor_list.cpp
  src/packing_io.cpp
  src/placement.cpp
  src/result_inputs.cpp
  src/sample_preparation.cpp
  src/simd_target.cpp
  src/simulation.cpp
  src/simulation_state.cpp
  src/stall_watch.cpp
  src/text.cpp
  src/thread_team.cpp
  src/triaxial_shear.cpp
  src/triaxial_analysis.cpp
  src/vtk_snapshot.cpp
  src/walls.cpp
)
target_include_directories(demcore PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)

# The contact-law loop, the free rotations and the element pass of free spheres and clumps once per
# instruction-set level (src/pair_kernel.hpp, src/rotation_kernel.hpp, src/sphere_kernel.hpp,
# src/clump_kernel.hpp, dem/simd_target.hpp), picked at run time: the rest is built for the
# baseline (or the build machine with DEM_NATIVE), these loops for each x86-64 level, so one binary
# runs on every x86-64 CPU at its best vector width. The
# target's -march comes after the directory's and wins. scalar: no vectorisation at all.
set(DEM_KERNEL_TARGETS scalar)
set(DEM_KERNEL_FLAGS_scalar -fno-tree-vectorize -Wno-unknown-pragmas)
if(CMAKE_SYSTEM_PROCESSOR MATCHES "x86_64|AMD64")
  list(APPEND DEM_KERNEL_TARGETS sse2 sse4 avx2 avx512)
  # Exactly the features that simd_target.cpp checks on the CPU before it uses a target.
  set(x86_sse4 -msse4.2 -mssse3 -mpopcnt)
  set(x86_avx2 ${x86_sse4} -mavx2 -mfma -mbmi -mbmi2)
  set(x86_avx512 ${x86_avx2} -mavx512f -mavx512bw -mavx512dq -mavx512vl -mavx512cd)
  list(APPEND DEM_KERNEL_FLAGS_scalar -march=x86-64)
  # -fno-trapping-math: the law's divisions and roots under a condition (a zero tangential force, a
  # sliding contact) are control flow that GCC if-converts only when they may run on every lane; AVX-512
  # masks them, but without this flag SSE and AVX2 fell back to scalar code (AVX2 2.8x slower than
  # AVX-512 on the pair loop). No FP traps are ever enabled, and the values are IEEE's either way.
  set(x86_vector -fopenmp-simd -fno-trapping-math)
  set(DEM_KERNEL_FLAGS_sse2 -march=x86-64 ${x86_vector})
  set(DEM_KERNEL_FLAGS_sse4 -march=x86-64 ${x86_sse4} ${x86_vector})
  set(DEM_KERNEL_FLAGS_avx2 -march=x86-64 ${x86_avx2} ${x86_vector})
  set(DEM_KERNEL_FLAGS_avx512 -march=x86-64 ${x86_avx512} ${x86_vector})
endif()
foreach(target IN LISTS DEM_KERNEL_TARGETS)
  add_library(demkernel_${target} OBJECT src/pair_kernel.cpp src/rotation_kernel.cpp src/sphere_kernel.cpp
                                         src/clump_kernel.cpp)
  target_include_directories(demkernel_${target} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/include)
  target_link_libraries(demkernel_${target} PRIVATE Eigen3::Eigen)
  target_compile_definitions(demkernel_${target} PRIVATE DEM_KERNEL_TARGET=${target})
  target_compile_options(demkernel_${target} PRIVATE ${DEM_KERNEL_FLAGS_${target}})
  target_sources(demcore PRIVATE $<TARGET_OBJECTS:demkernel_${target}>)
endforeach()
target_link_libraries(demcore PUBLIC Eigen3::Eigen OpenMP::OpenMP_CXX)
target_compile_definitions(demcore PUBLIC DEM_VERSION="${PROJECT_VERSION}")

# The record of a job (result.json, samples.csv), shared by demctl and dem-worker.
find_package(nlohmann_json 3.2 REQUIRED)
add_library(demjob src/job_report.cpp)
target_link_libraries(demjob PUBLIC demcore nlohmann_json::nlohmann_json)
