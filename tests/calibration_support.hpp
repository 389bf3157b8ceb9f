#pragma once
// A calibration campaign run in-process, the way the server's CampaignDriver runs it: plan, run each
// candidate's triaxial job (run_job), record, plan again; step (c) reuses the porosity bounds of the
// planner's bounds_from candidate, and with Settings::early_stop a candidate the early-stop rule
// decides is recorded with its bound (one replicate). Tests use it as the reference a service campaign must reproduce.
#include <cstdio>
#include <exception>
#include <vector>

#include "dem/calibration.hpp"
#include "dem/early_stop.hpp"
#include "dem/job.hpp"
#include "dem/triaxial_shear.hpp"

namespace dem::test {

struct InProcessCampaign {
  calibration::Plan plan;
  std::vector<calibration::Evaluation> history;
  std::vector<JobOutcome> outcomes;  ///< one per history entry (empty for a failed job)
};

/// The candidates' base of the DEM campaign tests: 2R, 150 elements, seed 5, E_c 10 MPa, alpha 0.3,
/// phi_mu 25 deg, a fast REFD (growth 1e-3, 5 friction steps), a fast shear (I = 2e-3) sampled every
/// 0.2% (0.05% in the first 1%): soft, small and short, so that one job takes seconds.
inline JobSpec small_campaign_base() {
  JobSpec b;
  b.kind = JobKind::Triaxial;
  b.sample.spheres_per_element = 2;
  b.sample.angularity = 0.8;
  b.sample.elements = 150;
  b.sample.seed = 5;
  b.material.contact_modulus = 10e6;
  b.material.stiffness_ratio = 0.3;
  b.material.friction_deg = 25.0;
  b.refd.growth_rate = 1e-3;
  b.refd.friction_steps = 5;
  b.triaxial.inertial_number = 2e-3;
  b.triaxial.sample_interval = 2e-3;
  b.triaxial.initial_sample_interval = 5e-4;
  return b;
}

inline InProcessCampaign run_campaign_in_process(const calibration::Settings& settings,
                                                 const calibration::Targets& targets, const JobSpec& base,
                                                 bool print = true) {
  InProcessCampaign c;
  const calibration::Parameters start = calibration::parameters_of(base);
  for (;;) {
    c.plan = calibration::plan(settings, targets, start, c.history);
    if (c.plan.done) return c;
    for (const calibration::Parameters& p : c.plan.candidates) {
      JobSpec spec = calibration::candidate_spec(base, p);
      if (c.plan.bounds_from >= 0) spec.bounds = c.outcomes.at(c.plan.bounds_from).bounds;
      calibration::Evaluation e;
      e.step = c.plan.step;
      e.params = p;
      try {
        c.outcomes.push_back(run_job(spec));
        e.ok = true;
        e.macro = c.outcomes.back().triaxial->macro;
        // The driver's early stop, on the whole curve (its verdict is that of the earliest prefix
        // that decides it: the same as on the streamed samples).
        if (settings.early_stop)
          if (const auto stop = calibration::early_stop(e.step, targets, settings,
                                                        curve_of(c.outcomes.back().triaxial->samples)))
            e.early_stop_bound = stop->bound;
      } catch (const std::exception& ex) {
        c.outcomes.emplace_back();
        if (print) std::printf("candidate failed: %s\n", ex.what());
      }
      if (print)
        std::printf("%-18s %dR ang %.3f alpha %.3f E_c %.4g phi_mu %.2f -> phi_c %.2f nu0 %.3f E0 %.4g phi_peak %.2f\n",
                    calibration::step_label(e.step), p.spheres_per_element, p.angularity, p.stiffness_ratio,
                    p.contact_modulus, p.friction_deg, e.macro.phi_c_deg, e.macro.nu0, e.macro.E0,
                    e.macro.phi_peak_deg);
      c.history.push_back(e);
    }
  }
}

}  // namespace dem::test
