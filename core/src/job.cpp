#include "dem/job.hpp"

#include <chrono>
#include <cmath>

#include "dem/element_template.hpp"
#include "dem/packing_io.hpp"
#include "validate.hpp"

namespace dem {

namespace {

constexpr std::size_t kMaxPackingBytes = 256u << 20;  // a packing of ~5 million spheres

/// Stage labels "k/n what" for the event stream.
class Stages {
 public:
  Stages(const JobEvents& events, int count) : events_(events), count_(count) {}
  void begin(const char* what) {
    if (events_.on_stage) events_.on_stage(std::to_string(++index_) + "/" + std::to_string(count_) + " " + what);
  }

 private:
  const JobEvents& events_;
  int count_;
  int index_ = 0;
};

}  // namespace

const char* job_kind_name(JobKind kind) {
  switch (kind) {
    case JobKind::PorosityBounds: return "porosity-bounds";
    case JobKind::Sample: return "sample";
    case JobKind::Triaxial: return "triaxial";
  }
  return "?";
}

void IsotropicParams::validate() const {
  detail::require(std::isfinite(tolerance) && tolerance > 0.0 && tolerance < 1.0, "isotropic.tolerance", tolerance,
                  "(0, 1)");
  detail::require(std::isfinite(unbalanced_max) && unbalanced_max > 0.0 && unbalanced_max < 1.0,
                  "isotropic.unbalanced_max", unbalanced_max, "(0, 1)");
  detail::require(max_steps > 0, "isotropic.max_steps", static_cast<double>(max_steps), "> 0");
}

void JobSpec::validate() const {
  material.validate();
  refd.validate();
  const bool from_packing = !packing.empty();
  if (from_packing) {
    if (kind != JobKind::Triaxial)
      throw std::invalid_argument(std::string("packing: given for a ") + job_kind_name(kind) +
                                  " job: allowed only for a triaxial job");
    detail::require(packing.size() <= kMaxPackingBytes, "packing [bytes]", static_cast<double>(packing.size()),
                    "<= " + std::to_string(kMaxPackingBytes));
  } else {
    sample.validate();
    check_not_crossable(ElementTemplate::standard(sample.spheres_per_element, sample.angularity),
                        sample.rmax_over_rmin);
  }
  if (kind == JobKind::PorosityBounds) return;
  detail::require(std::isfinite(rd) && rd >= 0.0 && rd <= 1.0, "rd", rd, "[0, 1] (fraction)");
  detail::require(std::isfinite(sigma3) && sigma3 > 0.0 && sigma3 >= refd.sigma0, "sigma3 [Pa]", sigma3,
                  "> 0 and >= refd.sigma0 = " + detail::format_value(refd.sigma0));
  if (bounds) {
    const double lo = bounds->n_min, hi = bounds->n_max;
    detail::require(std::isfinite(lo) && lo >= 0.0 && lo < 1.0, "bounds.n_min", lo, "[0, 1)");
    detail::require(std::isfinite(hi) && hi > lo && hi < 1.0, "bounds.n_max", hi,
                    "(n_min = " + detail::format_value(lo) + ", 1)");
  }
  isotropic.validate();
  if (kind == JobKind::Triaxial) {
    TriaxialParams t = triaxial;
    t.sigma3 = sigma3;
    t.validate();
  }
}

std::optional<double> JobOutcome::rd() const {
  if (!bounds_known || !isotropic) return std::nullopt;
  return relative_density(isotropic->porosity, bounds.n_min, bounds.n_max);
}

JobOutcome run_job(const JobSpec& spec, const JobEvents& events) {
  spec.validate();
  using Clock = std::chrono::steady_clock;
  const Clock::time_point t0 = Clock::now();
  JobOutcome out;
  const bool from_packing = !spec.packing.empty();
  const bool need_bounds = !spec.bounds && !from_packing;
  const int stages = spec.kind == JobKind::PorosityBounds
                         ? 1
                         : (need_bounds ? 1 : 0) + (from_packing ? 0 : 1) + 1 + (spec.kind == JobKind::Triaxial);
  Stages stage(events, stages);

  if (spec.bounds) {
    out.bounds = *spec.bounds;
    out.bounds_known = true;
  } else if (need_bounds) {
    stage.begin("porosity bounds");
    out.bounds = find_porosity_bounds(spec.sample, spec.material, spec.refd, events.on_progress);
    out.bounds_found = true;
    out.bounds_known = true;
  }
  if (spec.kind == JobKind::PorosityBounds) {
    out.wall_time_s = std::chrono::duration<double>(Clock::now() - t0).count();
    return out;
  }

  Simulation sim(spec.material);
  if (from_packing) {
    out.packing_elements = add_packing(sim, parse_packing_text(spec.packing, spec.packing_name));
    sim.sort_elements_spatially();
    sim.set_time_step(sim.stable_time_step());
    sim.set_threads(spec.sample.threads);
  } else {
    stage.begin("sample at RD");
    out.prepared =
        prepare_sample(spec.sample, spec.material, spec.refd, out.bounds, spec.rd, &sim, events.on_progress);
  }
  stage.begin("isotropic compression");
  out.isotropic = compress_isotropically(sim, spec.sigma3, spec.isotropic.tolerance, spec.isotropic.unbalanced_max,
                                         spec.isotropic.max_steps, events.on_progress);
  if (spec.kind == JobKind::Triaxial) {
    stage.begin("triaxial");
    TriaxialParams t = spec.triaxial;
    t.sigma3 = spec.sigma3;
    out.triaxial = run_triaxial(sim, t, events.on_sample, events.on_shear);
  }
  out.wall_time_s = std::chrono::duration<double>(Clock::now() - t0).count();
  return out;
}

}  // namespace dem
