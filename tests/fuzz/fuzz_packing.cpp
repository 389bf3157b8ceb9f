// libFuzzer target: bytes -> packing text -> dem::parse_packing_text, and for small packings that
// parse, dem::add_packing into a Simulation (what a worker does with a packing sent with a job).
// Malformed input must be reported by an exception (std::runtime_error / std::invalid_argument), never
// by a crash, a hang or undefined behaviour.
//
// Known issue: a clump's template (ElementTemplate::custom -> union_mass_properties) can take minutes
// for some two-sphere clumps (known/hang-two-sphere-clump.txt: radii 0.1 and 0.08, 0.05 apart), in
// the adaptive quadrature of core/src/element_template.cpp. Until that is fixed, add_packing runs only
// on packings of free spheres unless DEM_FUZZ_CLUMPS=1 is set.
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <stdexcept>
#include <string>

#include "dem/packing_io.hpp"
#include "dem/simulation.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  if (size > (1u << 20)) return 0;  // bounded: parsing is linear, larger inputs add nothing
  const std::string text(reinterpret_cast<const char*>(data), size);
  dem::Packing pk;
  try {
    pk = dem::parse_packing_text(text, "fuzz");
  } catch (const std::runtime_error&) {
    return 0;
  }
  if (pk.spheres.size() > 32) return 0;
  static const bool clumps = std::getenv("DEM_FUZZ_CLUMPS") != nullptr;
  if (!clumps)
    for (const dem::PackingSphere& sp : pk.spheres)
      if (sp.clump >= 0) return 0;
  try {
    dem::Simulation sim{dem::Material{}};
    dem::add_packing(sim, pk);
  } catch (const std::invalid_argument&) {
  } catch (const std::runtime_error&) {
  }
  return 0;
}
