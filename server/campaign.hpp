#pragma once
// Calibration campaigns in the server (paper 4.4, Fig. 18): the experiment check, the campaign spec
// completed from its experiment, the user's view of a campaign (the planner run over its stored
// history), and the driver thread that submits the next round when one has ended.
//
// The campaign's whole state is its stored candidates and their jobs (store.hpp): the planner
// (dem/calibration.hpp) replays them, so a restarted server carries on where it was.
#include <condition_variable>
#include <cstdint>
#include <functional>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "dem/calibration.hpp"
#include "dem/v1/dem.pb.h"
#include "store.hpp"

namespace dem::server {

/// Checks an experiment to import (name, sigma3, rd, points) and computes its macro parameters with
/// the same definitions as for jobs (analyse_triaxial). Throws RequestError(InvalidArgument) naming
/// the field, the value and the allowed range.
v1::Experiment prepare_experiment(const v1::Experiment& in);

/// The experiments campaign `spec` runs at, from the store, in order (spec.experiment first). Throws
/// RequestError(NotFound) naming an unknown one.
std::vector<v1::Experiment> campaign_experiments(Store& store, const v1::CampaignSpec& spec);

/// The spec as stored: base.kind triaxial, rd and sigma3 from the first experiment, final_strain
/// (when 0) the experiment's largest eps1 (more_final_strains likewise for the others), settings with
/// every default explicit. Checks the experiments (distinct, at most kMaxExperiments), the settings,
/// the targets and the candidates at the starting values and at each range end, at every
/// experiment. `experiments` as campaign_experiments gives them. Throws RequestError(InvalidArgument).
v1::CampaignSpec complete_campaign_spec(const v1::CampaignSpec& in, const std::vector<v1::Experiment>& experiments,
                                        const SubmissionLimits& limits);
/// A campaign on one experiment.
inline v1::CampaignSpec complete_campaign_spec(const v1::CampaignSpec& in, const v1::Experiment& experiment,
                                               const SubmissionLimits& limits) {
  return complete_campaign_spec(in, std::vector<v1::Experiment>{experiment}, limits);
}

/// The planner over a stored campaign: its history as evaluations, the plan, and the view.
struct CampaignState {
  calibration::Plan plan;
  v1::Campaign view;  ///< everything the user sees (GetCampaign)
};
/// Throws std::invalid_argument when the stored history is not the planner's (never in practice).
/// `experiments` as campaign_experiments gives them for record.spec.
CampaignState campaign_state(const CampaignRecord& record, const std::vector<v1::Experiment>& experiments);
/// A campaign on one experiment.
inline CampaignState campaign_state(const CampaignRecord& record, const v1::Experiment& experiment) {
  return campaign_state(record, std::vector<v1::Experiment>{experiment});
}

/// Advances running campaigns: whenever every job of a campaign's last round has ended, plans and
/// submits the next round, or records the result. One thread; woken by job changes, and every
/// `poll` anyway (a change may arrive while it is busy).
class CampaignDriver {
 public:
  using Log = std::function<void(const std::string&)>;
  CampaignDriver(Store& store, Log log, std::chrono::milliseconds poll = std::chrono::milliseconds(1000));
  ~CampaignDriver();
  CampaignDriver(const CampaignDriver&) = delete;
  CampaignDriver& operator=(const CampaignDriver&) = delete;

  void wake();
  /// One pass over the running campaigns (what the thread does when woken).
  void advance_all();

 private:
  void advance(std::int64_t id);
  void run();

  Store& store_;
  Log log_;
  std::chrono::milliseconds poll_;
  std::mutex mu_;
  std::condition_variable cv_;
  bool woken_ = false;
  bool stop_ = false;
  std::thread thread_;
};

}  // namespace dem::server
