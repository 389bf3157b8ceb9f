#pragma once
// What one job may ask for beyond its fields' own ranges: set by whoever runs it (dem-server's
// operator with --max-elements; demctl run keeps the defaults). Checked by JobSpec::validate.
#include <cstddef>
#include <string>

namespace dem {

struct JobLimits {
  static constexpr int kMaxElements = 10'000'000;
  static constexpr std::size_t kMaxPackingBytes = 256u << 20;  ///< a packing of ~5 million spheres
  int max_elements = kMaxElements;  ///< sample.elements, and the elements of a given packing
  std::size_t max_packing_bytes = kMaxPackingBytes;  ///< a given packing's text [bytes]
  /// Appended to a refusal of max_elements / max_packing_bytes (e.g. "on this server (--max-elements)").
  std::string elements_source, packing_source;
};

}  // namespace dem
