// libFuzzer target: bytes -> dem.v1.ImportExperimentRequest -> prepare_experiment (the server's check
// of an imported experiment and its macro parameters), and the same bytes as a
// dem.v1.StartCampaignRequest -> complete_campaign_spec against a valid experiment (issue 23). Must
// never crash, hang or trip ASan/UBSan; the only exception allowed is RequestError(InvalidArgument)
// with a bounded message naming what is allowed.
#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <string>

#include <google/protobuf/stubs/logging.h>

#include "campaign.hpp"
#include "dem/v1/dem.pb.h"
#include "fuzz_support.hpp"
#include "submission.hpp"

namespace {

constexpr const char* kTarget = "fuzz_experiment";

template <class F>
void refused_well(F&& check) {
  dem::fuzz::refused_well(kTarget, check, /*printable=*/false);
}

/// A drained compression test the campaigns are completed against (the store tests' analytic one).
const dem::v1::Experiment& valid_experiment() {
  static const dem::v1::Experiment e = [] {
    dem::v1::Experiment in;
    in.set_name("analytic");
    in.set_sigma3_pa(100e3);
    in.set_rd(0.7);
    for (int i = 0; i < 50; ++i) {
      dem::v1::ExperimentPoint* p = in.add_points();
      p->set_eps1(0.2 * i / 49);
      p->set_q_pa(1e5 * std::min(1.0, p->eps1() * 50));
      p->set_eps_v(0.0);
    }
    return dem::server::prepare_experiment(in);
  }();
  return e;
}

}  // namespace

extern "C" int LLVMFuzzerInitialize(int*, char***) {
  google::protobuf::SetLogHandler(nullptr);
  (void)valid_experiment();
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  if (size > (1u << 24)) return 0;
  dem::v1::ImportExperimentRequest import;
  if (import.ParseFromArray(data, static_cast<int>(size)))
    refused_well([&] { (void)dem::server::prepare_experiment(import.experiment()); });
  dem::v1::StartCampaignRequest start;
  if (start.ParseFromArray(data, static_cast<int>(size))) {
    static const dem::server::SubmissionLimits limits;
    refused_well([&] { (void)dem::server::complete_campaign_spec(start.spec(), valid_experiment(), limits); });
  }
  return 0;
}
