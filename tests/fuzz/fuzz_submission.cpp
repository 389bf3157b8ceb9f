// libFuzzer target: bytes -> dem.v1.SubmitJobRequest -> validate_submission (the server's whole
// request check) with the default limits, then the job-spec decoding on its own (wire::from_proto) and
// its round trip through to_proto. Must never crash, hang or trip ASan/UBSan; the only exception
// validate_submission may throw is RequestError(InvalidArgument) with a message.
#include <cstddef>
#include <cstdint>
#include <stdexcept>

#include <google/protobuf/stubs/logging.h>

#include "convert.hpp"
#include "dem/v1/dem.pb.h"
#include "fuzz_support.hpp"
#include "submission.hpp"

namespace {

[[noreturn]] void fail(const char* what, const std::string& detail = {}) { dem::fuzz::fail("fuzz_submission", what, detail); }

}  // namespace

// Protobuf logs every string field that is not UTF-8 (a parse failure, the common case here).
extern "C" int LLVMFuzzerInitialize(int*, char***) {
  google::protobuf::SetLogHandler(nullptr);
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  if (size > (1u << 24)) return 0;
  dem::v1::SubmitJobRequest req;
  if (!req.ParseFromArray(data, static_cast<int>(size))) return 0;

  static const dem::server::SubmissionLimits limits;
  bool accepted = false;
  try {
    dem::server::validate_submission(req.spec(), req.sweep(), limits);
    accepted = true;
  } catch (const dem::server::RequestError& e) {
    if (e.code() != dem::server::RequestError::Code::InvalidArgument) fail("not InvalidArgument:", e.what());
    const std::string msg = e.what();
    // "FIELD = VALUE: allowed RANGE" (a packing's parse error also says what is allowed).
    if (msg.find(" = ") == std::string::npos && msg.find(": ") == std::string::npos) fail("no field in:", msg);
    if (msg.find("allowed") == std::string::npos) fail("no allowed range in:", msg);
    if (msg.size() > 4096) fail("message too long:", msg.substr(0, 200));
  }
  // Other exception types escape and abort the run: validate_submission must not throw them.

  // The decoding on its own: every spec with a known kind decodes, and re-encoding is stable.
  try {
    const dem::JobSpec s = dem::wire::from_proto(req.spec(), 1);
    const dem::v1::JobSpec w2 = dem::wire::to_proto(s);
    const dem::v1::JobSpec w3 = dem::wire::to_proto(dem::wire::from_proto(w2, 1));
    if (w2.SerializeAsString() != w3.SerializeAsString()) fail("to_proto(from_proto(w)) not stable");
    if (accepted) s.validate();  // an accepted spec passes core validation on its own as well
  } catch (const std::invalid_argument& e) {
    if (accepted) fail("accepted but from_proto/validate threw:", e.what());
  }
  return 0;
}
