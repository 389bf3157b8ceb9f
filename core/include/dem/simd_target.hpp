#pragma once
// Which instruction set the vectorised hot loops (the contact law over the pair list, the free
// rotations, the element pass of free spheres and clumps) run with. One binary carries the loops
// compiled for every x86-64 level and picks the best the CPU has when it first
// runs, so a build made on an AVX-512 host also runs on an AVX2 host (a mixed cluster, a worker
// resuming another's checkpoint) instead of dying with SIGILL. All targets give bit-identical results
// (test_system's Determinism tests run each one the machine has and compare).
//
// $DEM_SIMD=NAME (scalar, sse2, sse4, avx2, avx512) restricts a process to one target, for tests,
// benchmarks or a suspected CPU problem; a name that is unknown or not supported here is reported
// on stderr and the best target is used.
#include <optional>
#include <string>
#include <string_view>
#include <vector>

namespace dem::simd {

/// Slowest first. scalar: no vectors; sse2: the x86-64 baseline; sse4: x86-64-v2; avx2: x86-64-v3
/// (AVX2, FMA hardware, but FMA is never used: -ffp-contract=off); avx512: x86-64-v4.
enum class Target { scalar, sse2, sse4, avx2, avx512 };

const char* name(Target t);
std::optional<Target> parse(std::string_view name);
/// "scalar, sse2, sse4, avx2, avx512": the names this build knows.
std::string known_names();

/// The targets this build has and this CPU can run, slowest first (scalar always).
std::vector<Target> supported();
/// The target in use: $DEM_SIMD when it names a supported target, else the best supported one.
Target active();
/// Use `t` from now on, in this process; throws std::invalid_argument naming it and the supported
/// targets when it is not supported here.
void set_active(Target t);

}  // namespace dem::simd
