#pragma once
// The inputs that identify a result, written once. A prepared sample (and the porosity bounds found
// on the way) depends on the material, the sample (not threads) and the REFD parameters; the same
// sample at a target RD also on rd. Every cache key and fingerprint of them is a writer over this
// one list: dem-server's bounds and prepared-sample cache keys (text), and the fingerprints that
// checkpoints and prepared samples carry (job_spec_fingerprint, prepared_sample_fingerprint).
#include <cstdint>
#include <string>

#include "dem/job.hpp"

namespace dem {

/// Receives the inputs in one fixed order, each by its wire name ("refd.sigma0_pa").
class InputSink {
 public:
  virtual ~InputSink() = default;
  virtual void f64(const char* name, double v) = 0;
  virtual void i32(const char* name, std::int32_t v) = 0;
  virtual void i64(const char* name, std::int64_t v) = 0;
  virtual void u64(const char* name, std::uint64_t v) = 0;
  /// An input added after the first keys and fingerprints were made, given only when `present`
  /// (set to other than its "off" value), so that the keys and fingerprints of specs without it hold.
  virtual void optional_f64(const char* name, double v, bool present) = 0;
  /// The same for an input that is a choice, by its name ("rd_at", "sigma3").
  virtual void optional_text(const char* name, const char* v, bool present) = 0;
};

/// What porosity bounds and a prepared sample depend on: material, sample (not threads), refd.
void visit_preparation_inputs(const JobSpec& spec, InputSink& sink);
/// The above and the target rd, and rd_at when Sigma3 (its sample depends on sigma3 too, and is never
/// shared): everything a prepared sample at rd depends on but the bounds, which follow from the
/// preparation inputs.
void visit_prepared_inputs(const JobSpec& spec, InputSink& sink);

/// Canonical texts of the lists ("key_version=2;material.contact_modulus_pa=...", doubles as
/// %.17g, -0 as 0): the keys under which dem-server caches porosity bounds and prepared samples.
std::string preparation_key(const JobSpec& spec);
std::string prepared_key(const JobSpec& spec);

}  // namespace dem
