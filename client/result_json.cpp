#include "result_json.hpp"

#include "dem/job_report.hpp"

namespace demctl {

nlohmann::json run_result_json(const RunOptions& o, const dem::JobOutcome& outcome, const nlohmann::json& snapshots,
                               const std::string& snapshots_pvd) {
  const dem::RunRecord record{"demctl", std::string("run ") + dem::job_kind_name(o.job.kind), o.argv};
  nlohmann::json j = dem::job_result_json(o.job.spec, outcome, record);
  j["inputs"]["out"] = o.out.string();
  if (!snapshots.is_null()) {
    j["snapshots"] = snapshots;
    j["snapshots_pvd"] = snapshots_pvd;
    dem::add_units(j);  // the units of the snapshot fields too
  }
  return j;
}

}  // namespace demctl
