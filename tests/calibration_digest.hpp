#pragma once
// A fingerprint of what the planner decides over a whole campaign, for pinning a behaviour across a
// change: a deterministic noisy analytic model with replicates, a 2R -> 3R closing-check switch and
// early-stopped step (d) candidates, driven to its end; every candidate's parameters and every
// outcome (status, reached, spread, interval, note) and the message, printed exactly (hex floats).
// Uses only the single-experiment API, so the same text is computed by the planner without
// several-experiment campaigns (main's, with the second pass: issue 21 part 3) and with them (part 6).
#include <cmath>
#include <cstdio>
#include <string>
#include <vector>

#include "dem/calibration.hpp"

namespace dem::test {

inline std::string hex(double v) {
  char b[40];
  std::snprintf(b, sizeof b, "%a", v);
  return b;
}

/// The campaign's text: one line per candidate, then the plan's outcomes and message, with the
/// planner's behaviour `revision` (Settings::revision: 1 one pass per model, 2 the second pass).
inline std::string single_experiment_campaign_digest(int revision) {
  using namespace dem::calibration;
  const auto model = [](const Parameters& p, int replicate) {
    MacroParameters m;
    const double shift = p.spheres_per_element == 3 ? 4.0 : 0.0;
    // Deterministic "noise": a function of the parameters and the replicate (common to both builds).
    const double noise = std::sin(1e3 * p.angularity + 37.0 * p.stiffness_ratio + 1e-8 * p.contact_modulus +
                                  3.1 * p.friction_deg + 1.7 * replicate);
    m.phi_c_deg = 22.0 + shift + 7.0 * p.angularity + 0.02 * (p.friction_deg - 25.0) + 0.3 * noise;
    m.nu0 = 0.32 - 0.25 * p.stiffness_ratio + 0.01 * p.angularity + 0.01 * noise;
    m.E0 = 0.02 * p.contact_modulus * (1.0 + 0.5 * p.stiffness_ratio) * (1.0 + 0.03 * noise);
    m.phi_peak_deg = m.phi_c_deg + 0.35 * (p.friction_deg - 15.0) + 0.5 * p.angularity + 0.2 * noise;
    m.psi_deg = (p.spheres_per_element == 2 ? 5.0 : 11.0) + 0.05 * (p.friction_deg - 25.0) + 0.5 * noise;
    return m;
  };
  Parameters truth;
  truth.spheres_per_element = 3;
  truth.angularity = 0.6;
  truth.stiffness_ratio = 0.2;
  truth.contact_modulus = 500e6;
  truth.friction_deg = 24.0;
  Targets t = targets_from(model(truth, 0));
  Settings s;
  s.budget = 400;
  s.candidates_per_round = 3;
  s.replicates = 3;
  s.revision = revision;
  Parameters start;
  start.angularity = 0.5;
  start.friction_deg = 40.0;
  std::vector<Evaluation> h;
  std::string out;
  Plan p;
  for (int round = 0; round < 200; ++round) {
    p = plan(s, t, start, h);
    if (p.done) break;
    for (const Parameters& c : p.candidates) {
      Evaluation e;
      e.step = p.step;
      e.params = c;
      e.ok = true;
      for (int r = 0; r < s.replicates; ++r) e.replicates.push_back(model(c, r));
      // Step (d) candidates far above the target are recorded as stopped early, with a bound.
      const double mean_peak = (e.replicates[0].phi_peak_deg + e.replicates[1].phi_peak_deg +
                                e.replicates[2].phi_peak_deg) / 3.0;
      if (e.step == Step::Friction && mean_peak > t.phi_peak_deg + 2.0) e.early_stop_bound = mean_peak - 1.0;
      out += std::string(step_label(e.step)) + " " + std::to_string(c.spheres_per_element) + "R " + hex(c.angularity) +
             " " + hex(c.stiffness_ratio) + " " + hex(c.contact_modulus) + " " + hex(c.friction_deg) +
             (e.early_stop_bound ? " stopped" : "") + "\n";
      h.push_back(e);
    }
  }
  for (const StepOutcome& o : p.steps)
    out += std::string(step_label(o.step)) + " pass " + std::to_string(o.pass) + " " + step_status_name(o.status) +
           " best " + std::to_string(o.best_index) +
           " target " + hex(o.target) + " reached " + hex(o.reached) + " sd " + hex(o.reached_sd) + " n " +
           std::to_string(o.reached_replicates) + " iv " + std::to_string(o.interval.available) + " " +
           hex(o.interval.estimate) + " " + hex(o.interval.low) + " " + hex(o.interval.high) + " " +
           o.interval.method + " | " + o.note + "\n";
  out += "best " + std::to_string(p.best_index) + " runs " + std::to_string(p.runs) + " " + p.message + "\n";
  return out;
}

/// FNV-1a, 64 bits: a short pin for a long text.
inline unsigned long long fnv1a(const std::string& s) {
  unsigned long long h = 1469598103934665603ull;
  for (unsigned char c : s) {
    h ^= c;
    h *= 1099511628211ull;
  }
  return h;
}

}  // namespace dem::test
