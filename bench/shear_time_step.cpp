// Does the shear's curve depend on its time step? (issue 18: the shear's time step.) Prepares one
// sample (REFD bounds, sample at the RD, isotropic compression to sigma3), then shears a copy of it at
// each time step safety given (the lateral servo's gains are per step: the same at every safety).
// Prints per safety: steps, seconds, sigma3 held, peak q, q and eps_v at a few strains; then each
// safety against the first: the largest |dq| before 5 % and over the second half of the shear (1 %
// moving average) over the peak q, the mean q over that half, and eps_v at the end. Give a safety 1 % off the first
// (e.g. 0.303 beside 0.3) to see how much any perturbation changes the curve.
//
// Usage: dem-shear-time-step [--elements 1000] [--model 3] [--ang 1.3] [--alpha 0.1] [--rd 73]
//        [--sigma3 200e3] [--final-strain 0.2] [--threads 2] [--safety 0.3,0.303,0.45,0.6,0.9]
//        [--csv-dir DIR]
#include <CLI/CLI.hpp>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <string>
#include <vector>

#include "dem/sample_preparation.hpp"
#include "dem/triaxial_shear.hpp"

namespace {

using dem::TriaxialSample;
using Clock = std::chrono::steady_clock;

double seconds_since(Clock::time_point t0) { return std::chrono::duration<double>(Clock::now() - t0).count(); }

// Mean of field over the samples with |eps1 - x| <= w / 2 (NaN if none).
template <class Field>
double smooth_at(const std::vector<TriaxialSample>& s, double x, Field field, double w = 0.01) {
  double sum = 0.0;
  int n = 0;
  for (const TriaxialSample& a : s)
    if (std::abs(a.eps1 - x) <= w / 2) sum += field(a), ++n;
  return n ? sum / n : std::nan("");
}

double q_of(const TriaxialSample& a) { return a.q; }
double eps_v_of(const TriaxialSample& a) { return a.eps_v; }

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"Shear one prepared sample at several time step safeties and compare the curves"};
  dem::SampleSpec sample;
  sample.elements = 1000;
  sample.threads = 2;
  dem::Material material;
  double rd = 73.0, sigma3 = 200e3, final_strain = 0.2;
  std::vector<double> safeties{0.3, 0.303, 0.45, 0.6, 0.9};
  std::string csv_dir;
  app.add_option("--elements", sample.elements, "elements")->check(CLI::Range(10, 1000000));
  app.add_option("--model", sample.spheres_per_element, "spheres per element (1..4)")->check(CLI::Range(1, 4));
  app.add_option("--ang", sample.angularity, "angularity");
  app.add_option("--alpha", material.stiffness_ratio, "k_s / k_n");
  app.add_option("--rd", rd, "target relative density [%]")->check(CLI::Range(0.0, 100.0));
  app.add_option("--sigma3", sigma3, "confining stress [Pa]")->check(CLI::PositiveNumber);
  app.add_option("--final-strain", final_strain, "final eps1 [-]")->check(CLI::Range(0.02, 0.9));
  app.add_option("--threads", sample.threads, "threads")->check(CLI::Range(1, 256));
  app.add_option("--safety", safeties, "time step safeties, the first the reference")->delimiter(',');
  app.add_option("--csv-dir", csv_dir, "write each curve as CSV here");
  CLI11_PARSE(app, argc, argv);

  const dem::RefdParams refd;
  const auto t0 = Clock::now();
  const dem::PorosityBounds bounds = dem::find_porosity_bounds(sample, material, refd);
  dem::Simulation prepared(material);
  const dem::SampleResult made = dem::prepare_sample(sample, material, refd, bounds, rd / 100.0, &prepared);
  const dem::IsotropicResult iso = dem::compress_isotropically(prepared, sigma3);
  std::printf("%d %dR elements, ang %g, alpha %g: n_min %.4f, n_max %.4f, RD %.1f %%, %ld isotropic steps (%.0f s)\n",
              sample.elements, sample.spheres_per_element, sample.angularity, material.stiffness_ratio,
              bounds.n_min, bounds.n_max, 100 * made.rd, iso.steps, seconds_since(t0));

  std::vector<std::vector<TriaxialSample>> curves;
  for (double s : safeties) {
    dem::Simulation sim = prepared;
    dem::TriaxialParams p;
    p.final_strain = final_strain;
    p.time_step_safety = s;
    const auto t1 = Clock::now();
    const dem::TriaxialResult r = dem::run_triaxial(sim, sigma3, p);
    double q_peak = 0.0;
    for (const TriaxialSample& a : r.samples) q_peak = std::max(q_peak, a.q);
    std::printf("safety %.3f: %ld steps, %.1f s, sigma3 within %.2f %%, q_peak %.1f kPa, q at 1/5 %% %.1f/%.1f kPa, "
                "eps_v at 5 %% / end %.5f / %.5f, unbalanced at the end %.4f\n",
                s, r.steps, seconds_since(t1), 100 * r.sigma3_max_deviation, q_peak / 1e3,
                smooth_at(r.samples, 0.01, q_of) / 1e3, smooth_at(r.samples, 0.05, q_of) / 1e3,
                smooth_at(r.samples, 0.05, eps_v_of), smooth_at(r.samples, final_strain - 0.005, eps_v_of),
                r.samples.back().unbalanced);
    if (!csv_dir.empty()) {
      std::ofstream out(csv_dir + "/shear_safety_" + std::to_string(s) + ".csv");
      out << "eps1,q,eps_v,unbalanced\n";
      for (const TriaxialSample& a : r.samples) out << a.eps1 << ',' << a.q << ',' << a.eps_v << ',' << a.unbalanced << '\n';
    }
    curves.push_back(r.samples);
  }

  const std::vector<TriaxialSample>& ref = curves.front();
  std::vector<double> before, after;
  for (double x = 0.005; x <= 0.05 + 1e-9; x += 0.001) before.push_back(x);
  for (double x = final_strain / 2; x <= final_strain - 0.005 + 1e-9; x += 0.001) after.push_back(x);
  double q_peak = 0.0;
  for (double x : before) q_peak = std::max(q_peak, smooth_at(ref, x, q_of));
  for (double x : after) q_peak = std::max(q_peak, smooth_at(ref, x, q_of));
  for (std::size_t k = 0; k < curves.size(); ++k) {
    const auto gap = [&](const std::vector<double>& grid) {
      double worst = 0.0;
      for (double x : grid) worst = std::max(worst, std::abs(smooth_at(curves[k], x, q_of) - smooth_at(ref, x, q_of)));
      return worst / q_peak;
    };
    double mean = 0.0;
    for (double x : after) mean += smooth_at(curves[k], x, q_of);
    mean /= after.empty() ? 1.0 : static_cast<double>(after.size());
    std::printf("safety %.3f against %.3f: max |dq| / q_peak %.2f %% (0.5-5 %%), %.2f %% (%.0f %%-end); mean q "
                "%.0f %%-end %.1f kPa; eps_v at the end %.5f\n",
                safeties[k], safeties[0], 100 * gap(before), 100 * gap(after), 50 * final_strain, 50 * final_strain,
                mean / 1e3,
                smooth_at(curves[k], final_strain - 0.005, eps_v_of));
  }
}
