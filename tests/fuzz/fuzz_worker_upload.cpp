// libFuzzer target: bytes -> a worker's uploads, checked as the server checks them (issue 23):
// dem.v1.CompleteRequest -> validate_upload for every job kind, and dem.v1.ReportRequest -> each
// sample (validate_sample, steps as the store chains them) and the progress (validate_progress).
// Must never crash, hang or trip ASan/UBSan; the only exception allowed is
// RequestError(InvalidArgument) with a message naming the field and what is allowed, of bounded size
// and without control characters (it reaches logs and the job's error).
#include <cstddef>
#include <cstdint>
#include <string>

#include <google/protobuf/stubs/logging.h>

#include "dem/v1/dem.pb.h"
#include "fuzz_support.hpp"
#include "submission.hpp"

namespace {

constexpr const char* kTarget = "fuzz_worker_upload";

/// A worker's upload refused as the server must: named, bounded, printable (it reaches the log).
template <class F>
void refused_well(F&& check) {
  dem::fuzz::refused_well(kTarget, check, /*printable=*/true);
}

}  // namespace

extern "C" int LLVMFuzzerInitialize(int*, char***) {
  google::protobuf::SetLogHandler(nullptr);
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  if (size > (1u << 24)) return 0;
  dem::v1::CompleteRequest complete;
  if (complete.ParseFromArray(data, static_cast<int>(size))) {
    for (int kind = dem::v1::JobKind_MIN; kind <= dem::v1::JobKind_MAX; ++kind)
      refused_well([&] { dem::server::validate_upload(complete, static_cast<dem::v1::JobKind>(kind)); });
  }
  dem::v1::ReportRequest report;
  if (report.ParseFromArray(data, static_cast<int>(size))) {
    refused_well([&] {
      std::int64_t previous = -1;
      for (int k = 0; k < report.samples_size(); ++k) {
        dem::server::validate_sample(report.samples(k), k, previous);
        previous = report.samples(k).step();
      }
    });
    if (report.has_progress()) refused_well([&] { dem::server::validate_progress(report.progress()); });
    refused_well([&] { dem::server::validate_worker_name(report.lease_id()); });
  }
  return 0;
}
