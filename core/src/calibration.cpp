// The calibration planner (dem/calibration.hpp has the method). plan() is a replay: it walks the
// steps from the start, proposes each round as it would have then, checks that the history holds
// exactly those candidates, and stops at the first round the history does not cover yet.
#include "dem/calibration.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <optional>
#include <stdexcept>
#include <utility>

#include <Eigen/Dense>

#include "dem/element_template.hpp"
#include "validate.hpp"

namespace dem::calibration {

namespace {

constexpr double kInteriorMargin = 0.05;     // the secant root is kept this far (of the bracket) inside

std::string fmt(double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.4g", v);
  return buf;
}

/// One step's parameter, its search coordinate u, its macro measure and how they relate.
struct StepModel {
  Step step;
  double resolution;   // in u: narrower brackets end the step
  int direction;       // sign of d measure / d u (Table 1 trends)
  double prior_slope;  // d measure / d u expected before two points are known; 0: none
  double spacing;      // h in u: first-round spacing and blind walk step

  double get(const Parameters& p) const {
    switch (step) {
      case Step::Angularity: return p.angularity;
      case Step::StiffnessRatio: return p.stiffness_ratio;
      case Step::ContactModulus: return std::log(p.contact_modulus);
      case Step::Friction: return p.friction_deg;
    }
    return 0.0;
  }
  void set(Parameters& p, double u) const {
    switch (step) {
      case Step::Angularity: p.angularity = u; break;
      case Step::StiffnessRatio: p.stiffness_ratio = u; break;
      case Step::ContactModulus: p.contact_modulus = std::exp(u); break;
      case Step::Friction: p.friction_deg = u; break;
    }
  }
  Range range(const Settings& s) const {
    switch (step) {
      case Step::Angularity: return s.angularity;
      case Step::StiffnessRatio: return s.stiffness_ratio;
      case Step::ContactModulus: return {std::log(s.contact_modulus.min), std::log(s.contact_modulus.max)};
      case Step::Friction: return s.friction_deg;
    }
    return {};
  }
  /// The macro value the step matches: ln E0 for E_c (E0 ~ E_c for a linear contact law, slope 1).
  double measure(const MacroParameters& m) const {
    switch (step) {
      case Step::Angularity: return m.phi_c_deg;
      case Step::StiffnessRatio: return m.nu0;
      case Step::ContactModulus: return std::log(std::max(m.E0, 1e-300));
      case Step::Friction: return m.phi_peak_deg;
    }
    return 0.0;
  }
  double target(const Targets& t) const {
    switch (step) {
      case Step::Angularity: return t.phi_c_deg;
      case Step::StiffnessRatio: return t.nu0;
      case Step::ContactModulus: return std::log(t.E0);
      case Step::Friction: return t.phi_peak_deg;
    }
    return 0.0;
  }
  /// The tolerance in measure units.
  double tolerance(const Settings& s) const {
    switch (step) {
      case Step::Angularity: return s.tolerance_phi_c_deg;
      case Step::StiffnessRatio: return s.tolerance_nu0;
      case Step::ContactModulus: return std::log1p(s.tolerance_E0);
      case Step::Friction: return s.tolerance_phi_peak_deg;
    }
    return 0.0;
  }
  /// What the user reads: E0 in Pa, not ln E0.
  double reported(double measure_value) const {
    return step == Step::ContactModulus ? std::exp(measure_value) : measure_value;
  }
  /// The parameter the user reads at coordinate u: E_c in Pa, not ln E_c.
  double parameter(double u) const { return step == Step::ContactModulus ? std::exp(u) : u; }
  /// The replicate standard deviation of the measure: of ln E0 by the delta method, sd(E0) / mean(E0).
  double measure_sd(const ReplicateSummary& r) const {
    switch (step) {
      case Step::Angularity: return r.sd.phi_c_deg;
      case Step::StiffnessRatio: return r.sd.nu0;
      case Step::ContactModulus: return r.mean.E0 > 0.0 ? r.sd.E0 / r.mean.E0 : 0.0;
      case Step::Friction: return r.sd.phi_peak_deg;
    }
    return 0.0;
  }
};

StepModel model_of(Step step) {
  switch (step) {
    case Step::Angularity: return {step, 0.01, +1, 0.0, 0.2};
    case Step::StiffnessRatio: return {step, 0.005, -1, 0.0, 0.1};
    case Step::ContactModulus: return {step, 0.01, +1, 1.0, std::log(1.5)};
    case Step::Friction: return {step, 0.1, +1, 0.0, 4.0};
  }
  return {step, 0.01, +1, 0.0, 0.1};
}

/// A candidate's replicates at one experiment, for the pooled spread.
struct ReplicateGroup {
  int n = 0;
  double measure_sd = 0.0;  // the replicates' sample standard deviation of the measure (0: n < 2)
};

struct Point {
  double u = 0.0;
  // direction * (measure - target), the mean over the experiments of each one's: increasing in u when
  // the trend holds (dem/calibration.hpp, several experiments)
  double e = 0.0;
  double measure = 0.0;     // the combined measure: mean over the experiments of the replicates' mean
  std::vector<double> measures;        // per experiment
  std::vector<ReplicateGroup> groups;  // per experiment (none when bounded)
  int n = 0;                // replicates that succeeded (the fewest at any experiment)
  bool meets_all = false;   // |measure_k - target_k| within the tolerance at every experiment
  bool ok = false;
  // Stopped early (Evaluation::early_stop_bound): `measure` is a lower bound, so only the sign of e
  // is known (it is > tolerance): never the best while a point with a value exists, not fitted.
  bool bounded = false;
  int index = -1;  // in the history
};

/// Where a step stands given its points: finished (with an outcome), or the next round in u.
struct Decision {
  bool finished = false;
  StepStatus status = StepStatus::Running;
  bool switch_model = false;
  std::vector<double> next_u;
  std::string note;
};

/// A step's fitted line (StepSearch::interval), kept for the same step of the model's later passes
/// (revision 4): a later pass's step that ends on its first point has no line of its own.
struct SlopeFit {
  double slope = 0.0;  // d measure / d u
  double sxx = 0.0;    // sum n_i (u_i - ubar)^2 of the points fitted
  double ss = 0.0;     // the step's pooled sum of (n - 1) sd^2, and its degrees of freedom
  int dof = 0;
  std::vector<int> indices;  // the step's history entries (their replicates are counted once)
  int pass = 0;        // the pass it was measured in
};

/// Replicate variance pooled over a set of candidates: sum (n - 1) sd^2 and its degrees of freedom.
struct PooledSpread {
  double ss = 0.0;
  int dof = 0;
  int candidates = 0;  // that contributed (two or more replicates at an experiment)
  std::string model;   // "2R", for the method's text
};

class StepSearch {
 public:
  StepSearch(const Settings& s, const std::vector<Targets>& t, const StepModel& m)
      : m_(m), range_(m.range(s)), tol_(m.tolerance(s)), k_(s.candidates_per_round), h_(m.spacing),
        experiment_noise_(s.revision >= 3) {
    double sum = 0.0;
    for (const Targets& x : t) {
      targets_.push_back(m.target(x));
      sum += targets_.back();
    }
    target_ = sum / static_cast<double>(t.size());
  }

  /// A history entry: at each experiment its replicates' summary, or an early stop's bound. Failed
  /// when any experiment has no value (no combined error).
  void add(double u, const Evaluation& ev, int index) {
    Point p;
    p.u = u;
    p.index = index;
    p.bounded = ev.early_stop_bound.has_value();
    p.ok = true;
    p.meets_all = true;
    double sum_measure = 0.0, sum_e = 0.0;
    for (std::size_t k = 0; k < targets_.size() && p.ok; ++k) {
      const ExperimentResult& x = at_experiment(ev, k);
      if (x.early_stop_bound.has_value() != p.bounded)
        throw std::invalid_argument("calibration history entry " + std::to_string(index) +
                                    " was stopped early at some experiments and not at others");
      double measure = 0.0;
      if (p.bounded) {
        measure = *x.early_stop_bound;
      } else {
        const ReplicateSummary r = summary_of(x);
        p.ok = r.n > 0;
        if (!p.ok) break;
        measure = m_.measure(r.mean);
        p.n = k == 0 ? r.n : std::min(p.n, r.n);
        p.groups.push_back({r.n, m_.measure_sd(r)});
      }
      const double e = m_.direction * (measure - targets_[k]);
      p.measures.push_back(measure);
      p.meets_all = p.meets_all && std::abs(e) <= tol_;
      sum_measure += measure;
      sum_e += e;
    }
    if (!p.ok) {
      Point failed;
      failed.u = u;
      failed.index = index;
      points_.push_back(failed);
      return;
    }
    p.measure = sum_measure / static_cast<double>(targets_.size());
    p.e = sum_e / static_cast<double>(targets_.size());
    points_.push_back(p);
  }
  /// An entry of an earlier step or pass whose parameters this round proposes again (the second
  /// pass's reuse): as add(), except that an early-stopped one has no value here. Its bound is on
  /// phi_peak from the round it was stopped in, not this step's measure, and not a value the search can
  /// fit: it joins as a candidate without a result, as a failed one does.
  void add_reused(double u, const Evaluation& ev, int index) {
    if (!ev.early_stop_bound) return add(u, ev, index);
    Point failed;
    failed.u = u;
    failed.index = index;
    points_.push_back(failed);
  }
  void clear() { points_.clear(); }

  /// The ok point with a value nearest the target: one that meets the tolerance at every experiment
  /// first (with one experiment, the smallest |e| is such a point when any is), else the compromise,
  /// the smallest mean |e|; when every ok point was stopped early, the one with the smallest bound;
  /// nullptr when none is ok.
  const Point* best() const {
    const auto nearer = [](const Point& p, const Point& b) {
      if (p.meets_all != b.meets_all) return p.meets_all;
      return std::abs(p.e) < std::abs(b.e);
    };
    const Point* b = nullptr;
    for (const Point& p : points_)
      if (p.ok && !p.bounded && (!b || nearer(p, *b))) b = &p;
    if (b) return b;
    for (const Point& p : points_)
      if (p.ok && (!b || std::abs(p.e) < std::abs(b->e))) b = &p;
    return b;
  }

  /// `probe` (revision 6): a best that meets the tolerance on its own (the step's one point) gets one
  /// more candidate h from it, toward the target's side, so that the step has a slope.
  Decision decide(double u0, bool can_switch, bool probe = false) const {
    Decision d;
    const Point* b = best();
    if (b && b->meets_all) {
      int valued = 0;
      for (const Point& p : points_) valued += p.ok && !p.bounded;
      if (probe && valued == 1) {
        const double toward = b->e > 0.0 ? -h_ : h_;
        for (double u : fresh({b->u + toward, b->u - toward}))
          if (std::abs(u - b->u) >= m_.resolution) {
            d.next_u = {u};
            return d;
          }
      }
      return finish(StepStatus::Converged);
    }
    std::vector<Point> ok;
    for (const Point& p : points_)
      if (p.ok) ok.push_back(p);
    std::sort(ok.begin(), ok.end(), [](const Point& a, const Point& c) { return a.u < c.u; });

    std::vector<double> want;
    if (ok.empty()) {
      // Nothing evaluated yet, or every candidate failed: the first round's sequence, continued
      // past the points tried (a failed candidate is replaced by the next point of the sequence).
      d.next_u = first_round(clamp(u0));
      if (d.next_u.empty()) return finish(StepStatus::Exhausted);
      return d;
    } else if (const auto br = bracket(ok)) {
      const Point& lo = ok[*br];
      const Point& hi = ok[*br + 1];
      const double w = hi.u - lo.u;
      if (w <= m_.resolution) return finish(StepStatus::Resolution);
      if (lo.bounded || hi.bounded) {
        // An end known only by its sign: no secant; the bracket split evenly.
        for (int j = 1; j <= k_; ++j) want.push_back(lo.u + w * j / (k_ + 1));
      } else {
        double root = lo.u - lo.e * (hi.u - lo.u) / (hi.e - lo.e);
        root = std::clamp(root, lo.u + kInteriorMargin * w, hi.u - kInteriorMargin * w);
        want.push_back(root);
        for (int j = 1; j < k_; ++j) want.push_back(lo.u + w * j / k_);
      }
    } else {
      // Every point on one side of the target: walk toward it.
      const bool up = ok.front().e < 0.0;  // measure too low (in the trend's sense): larger u
      const Point& edge = up ? ok.back() : ok.front();
      const double end = up ? range_.max : range_.min;
      if (std::abs(edge.u - end) <= 1e-12 * std::max(1.0, std::abs(end))) {
        Decision out = finish(StepStatus::OutOfRange);
        out.switch_model = can_switch;
        return out;
      }
      // The estimate, then as many again beyond it (so that a round likely brackets the target),
      // clipped at the range end (reached: the next round knows whether the target is reachable).
      const double next = walk(ok, edge, up, end);
      for (int j = 0; j < k_; ++j) want.push_back(up ? std::min(end, next + j * (next - edge.u)) : std::max(end, next + j * (next - edge.u)));
    }
    d.next_u = fresh(want);
    if (d.next_u.empty()) return finish(StepStatus::Exhausted);
    return d;
  }

  double target() const { return target_; }
  /// Each experiment's target, in measure units.
  const std::vector<double>& targets() const { return targets_; }

  /// The slope de/du the step measured: the secant of its best point and the nearest evaluated one
  /// in u; 0 when there is none or it has the wrong sign (a later pass's prior, file comment).
  double measured_slope() const {
    const Point* b = best();
    if (!b) return 0.0;
    const Point* nearest = nullptr;
    for (const Point& p : points_)
      if (p.ok && p.u != b->u && (!nearest || std::abs(p.u - b->u) < std::abs(nearest->u - b->u))) nearest = &p;
    if (!nearest) return 0.0;
    const double slope = (nearest->e - b->e) / (nearest->u - b->u);
    return slope > 0.0 ? slope : 0.0;
  }

  /// The interval of the step's parameter around `b`, the best point (dem/calibration.hpp's file
  /// comment has the method). `earlier`: the same step's line from an earlier pass of the model, used
  /// when this step's own points give no resolved slope (revision 4); `measured`, when given,
  /// receives this step's own line when its slope is resolved, for a later pass.
  /// `pooled`, when given (revision 5), is the spread of the step's measure over the whole model's
  /// candidates, used instead of the step's own (and the earlier line's).
  StepInterval interval(const Point& b, const SlopeFit* earlier = nullptr, SlopeFit* measured = nullptr,
                        const PooledSpread* pooled = nullptr) const {
    StepInterval iv;
    iv.replicates = b.n;
    if (b.bounded) {
      iv.method = "no interval (the best candidate was stopped early: a bound, no value)";
      return iv;
    }
    // The pooled replicate variance of the step's candidates with two or more replicates, over every
    // experiment; the combined measure (a mean of K experiments' means) has 1/K of it per replicate.
    double ss = 0.0;
    int dof = 0;
    std::vector<int> indices;
    for (const Point& p : points_) {
      indices.push_back(p.index);
      for (const ReplicateGroup& g : p.groups)
        if (g.n >= 2) {
          ss += (g.n - 1) * g.measure_sd * g.measure_sd;
          dof += g.n - 1;
        }
    }
    // The local slope: weighted least squares over the ok points within 2h of the best (at least its
    // nearest neighbour), each mean weighted by its replicate count.
    std::vector<const Point*> near;
    const Point* nearest = nullptr;
    for (const Point& p : points_) {
      if (!p.ok || p.bounded || &p == &b) continue;
      if (std::abs(p.u - b.u) <= 2.0 * h_ + 1e-12) near.push_back(&p);
      if (p.u != b.u && (!nearest || std::abs(p.u - b.u) < std::abs(nearest->u - b.u)))
        nearest = &p;
    }
    if (near.empty() && nearest) near.push_back(nearest);
    near.push_back(&b);
    double w = 0.0, wu = 0.0, wy = 0.0;
    for (const Point* p : near) {
      w += p->n;
      wu += p->n * p->u;
      wy += p->n * p->measure;
    }
    double ubar = wu / w, ybar = wy / w;
    double sxx = 0.0, sxy = 0.0;
    for (const Point* p : near) {
      sxx += p->n * (p->u - ubar) * (p->u - ubar);
      sxy += p->n * (p->u - ubar) * (p->measure - ybar);
    }
    const bool own_line = near.size() >= 2 && sxx > 0.0;
    double slope = own_line ? sxy / sxx : 0.0;
    // Resolved: the trend's sign and |b| > t se(b) (the Fieller condition), at the spread s of dof.
    const auto resolved = [this](double b, double s_xx, double s, int n_dof) {
      return m_.direction * b > 0.0 && std::abs(b) > student_t_975(n_dof) * (s / std::sqrt(s_xx));
    };
    // The pooled spread of the combined measure (a mean of K experiments' means: 1/K of the variance).
    const auto spread_of = [this](double sum_sq, int n_dof) {
      return std::sqrt(std::max(sum_sq, 0.0) / n_dof) / std::sqrt(static_cast<double>(targets_.size()));
    };
    // The spread the interval uses: the step's own, or (revision 5) the whole model's.
    const double own_ss = ss;
    const int own_dof = dof;
    if (pooled) ss = pooled->ss, dof = pooled->dof;
    const double own_spread = dof > 0 ? spread_of(ss, dof) : 0.0;
    const bool own_ok = own_line && dof > 0 && resolved(slope, sxx, own_spread, dof);
    if (own_ok && measured) *measured = {slope, sxx, own_ss, own_dof, indices, 0};  // a later pass's line
    // Without a resolved line of its own (revision 4, a later pass): the earlier pass's line through
    // the best point, its slope and Sxx, with the spread pooled over both steps' replicates (the same
    // material's sample noise), each history entry counted once; revision 5's model-wide spread has
    // them all already.
    const bool borrowed = !own_ok && earlier;
    if (borrowed) {
      slope = earlier->slope;
      sxx = earlier->sxx;
    }
    if (borrowed && !pooled) {
      ss += earlier->ss;
      dof += earlier->dof;
      for (const Point& p : points_)
        if (std::find(earlier->indices.begin(), earlier->indices.end(), p.index) != earlier->indices.end())
          for (const ReplicateGroup& g : p.groups)
            if (g.n >= 2) {
              ss -= (g.n - 1) * g.measure_sd * g.measure_sd;
              dof -= g.n - 1;
            }
    }
    iv.dof = dof;
    if (iv.dof == 0) {
      iv.method = "no interval (1 replicate)";
      return iv;
    }
    iv.spread = spread_of(ss, iv.dof);
    if (!own_line && !borrowed) {
      iv.method = "no interval (one evaluated candidate in the step: no slope)";
      return iv;
    }
    const double se_slope = iv.spread / std::sqrt(sxx);
    const double t = student_t_975(iv.dof);
    iv.slope = slope;
    if (!resolved(slope, sxx, iv.spread, iv.dof)) {
      iv.method = "no interval (the slope " + fmt(slope) + " +- " + fmt(t * se_slope) +
                  " is not resolved by the replicate spread" + (borrowed ? ", from pass " + std::to_string(earlier->pass) : "") + ")";
      return iv;
    }
    // The root of the fitted line, and its delta-method standard error (inverse regression):
    // se(u^)^2 = s^2 / b^2 * (1 / m + 1 / N + (u^ - ubar)^2 / Sxx), N the replicates of the points
    // used, m = 1 the experiment (revision 3): one sample of the material with a replicate's scatter,
    // so its value is as uncertain as one replicate's (revisions before 3: m infinite, an exact target).
    // A borrowed line passes through the one point: ubar, ybar, N its u, mean and replicates, and
    // Sxx the earlier fit's, so that (u^ - u_b)^2 / Sxx is the earlier slope's own uncertainty.
    if (borrowed) {
      ubar = b.u;
      ybar = b.measure;
      w = b.n;
    }
    const double u_hat = ubar + (target_ - ybar) / slope;
    const double lever = (experiment_noise_ ? 1.0 : 0.0) + 1.0 / w + (u_hat - ubar) * (u_hat - ubar) / sxx;
    const double se_u = iv.spread / std::abs(slope) * std::sqrt(lever);
    iv.available = true;
    iv.effective_replicates = 1.0 / lever;
    iv.half_width = t * se_u;
    iv.estimate = m_.parameter(u_hat);
    iv.low = m_.parameter(u_hat - iv.half_width);
    iv.high = m_.parameter(u_hat + iv.half_width);
    const std::string over =
        pooled ? " over the " + std::to_string(pooled->candidates) + " " + pooled->model + " candidates" : "";
    iv.method = "95 % delta method (inverse regression): replicate spread " + fmt(iv.spread) + " (pooled" + over + ", " +
                std::to_string(iv.dof) + " dof, t = " + fmt(t) + "), slope " + fmt(slope) +
                (borrowed ? " from pass " + std::to_string(earlier->pass) + "'s candidates of this step (this pass's: " +
                                (own_line ? "a slope not resolved" : "one candidate") + ")"
                          : " from " + std::to_string(near.size()) + " candidates") +
                ", " + std::to_string(b.n) + " replicates at the best";
    if (targets_.size() > 1)
      iv.method += "; of the mean over " + std::to_string(targets_.size()) + " experiments";
    return iv;
  }

 private:
  Decision finish(StepStatus status) const {
    Decision d;
    d.finished = true;
    d.status = status;
    return d;
  }
  double clamp(double u) const { return std::clamp(u, range_.min, range_.max); }

  /// The first k_ fresh points of u0, u0 + h, u0 - h, u0 + 2h, ... clipped into the range: the first
  /// round, and after failures the points after those tried, until the sequence has covered the range.
  std::vector<double> first_round(double u0) const {
    const int reach = static_cast<int>(std::ceil((range_.max - range_.min) / h_)) + 1;
    std::vector<double> seq{u0};
    for (int j = 1; j <= 2 * reach; ++j) seq.push_back(clamp(u0 + h_ * ((j + 1) / 2) * (j % 2 == 1 ? 1.0 : -1.0)));
    // Nothing tried: the sequence's first k_ (fewer where an end clips two onto one).
    if (points_.empty()) return fresh({seq.begin(), seq.begin() + std::min<std::ptrdiff_t>(k_, std::ssize(seq))});
    std::vector<double> u = fresh(seq);
    if (std::ssize(u) > k_) u.resize(k_);
    return u;
  }

  /// The sign change nearest the target: index i of the pair (ok[i], ok[i+1]).
  static std::optional<std::size_t> bracket(const std::vector<Point>& ok) {
    std::optional<std::size_t> best;
    double best_e = 0.0;
    for (std::size_t i = 0; i + 1 < ok.size(); ++i) {
      if ((ok[i].e < 0.0) == (ok[i + 1].e < 0.0)) continue;
      const double e = std::min(std::abs(ok[i].e), std::abs(ok[i + 1].e));
      if (!best || e < best_e) {
        best = i;
        best_e = e;
      }
    }
    return best;
  }

  /// Next u beyond `edge` toward `end`: the secant through the two outermost points when it has the
  /// trend's sign, else the prior slope, else a blind step h; never past the end.
  double walk(const std::vector<Point>& ok, const Point& edge, bool up, double end) const {
    double slope = 0.0;
    if (!edge.bounded) {  // a bound's e is not its size: from it, only the blind step
      if (ok.size() >= 2) {
        const Point& inner = up ? ok[ok.size() - 2] : ok[1];
        if (!inner.bounded && edge.u != inner.u) slope = (edge.e - inner.e) / (edge.u - inner.u);
      }
      if (!(slope > 0.0) && m_.prior_slope > 0.0) slope = m_.prior_slope;
    }
    double next = slope > 0.0 ? edge.u - edge.e / slope : edge.u + (up ? h_ : -h_);
    // At least one resolution beyond the edge, so that a flat secant still moves.
    if (up) {
      next = std::min(std::max(next, edge.u + m_.resolution), end);
    } else {
      next = std::max(std::min(next, edge.u - m_.resolution), end);
    }
    return next;
  }

  /// Drops candidates within half a resolution of a tried point or of each other. One that falls on a
  /// failed point is replaced by the point halfway to the nearest evaluated one, halved again while
  /// that was tried too, until within a resolution of it (then dropped).
  std::vector<double> fresh(const std::vector<double>& want) const {
    std::vector<double> out;
    const double gap = 0.5 * m_.resolution;
    const auto tried = [&](double u) -> const Point* {
      for (const Point& p : points_)
        if (std::abs(p.u - u) < gap) return &p;
      return nullptr;
    };
    for (double u : want) {
      u = clamp(u);
      const Point* hit = tried(u);
      if (hit && !hit->ok) {
        const Point* good = nullptr;
        for (const Point& p : points_)
          if (p.ok && (!good || std::abs(p.u - u) < std::abs(good->u - u))) good = &p;
        while (good && (hit = tried(u)) && !hit->ok && std::abs(u - good->u) >= m_.resolution)
          u = 0.5 * (u + good->u);
        hit = tried(u);
      }
      bool near = hit != nullptr;
      for (double v : out) near = near || std::abs(v - u) < gap;
      if (!near) out.push_back(u);
    }
    return out;
  }

  StepModel m_;
  Range range_;
  std::vector<double> targets_;  // per experiment, in measure units
  double target_;                // their mean: the combined target
  double tol_;
  int k_;
  double h_;
  bool experiment_noise_;  // the interval counts the experiment's own sample noise (revision 3)
  std::vector<Point> points_;
};

/// "[A, B]". Built by appends: "[" + std::string trips a false -Wrestrict in GCC 12.
std::string closed_interval(const std::string& a, const std::string& b) {
  std::string s(1, '[');
  s.append(a).append(", ").append(b).push_back(']');
  return s;
}

void require_range(const std::string& field, const Range& r, double lo, double hi) {
  detail::require(std::isfinite(r.min) && r.min >= lo && r.min <= hi, field + ".min", r.min,
                  closed_interval(shown_number(lo), shown_number(hi)));
  detail::require(std::isfinite(r.max) && r.max >= r.min && r.max <= hi, field + ".max", r.max,
                  closed_interval(field + ".min = " + shown_number(r.min), shown_number(hi)));
}

/// The note of a finished step, for the user.
std::string step_note(const StepModel& m, StepStatus status, const Parameters& at, double target) {
  const std::string what = step_label(m.step);
  switch (status) {
    case StepStatus::OutOfRange:
      return std::string(what) + ": the target " + fmt(m.reported(target)) + " lies beyond the search range (best at " +
             fmt(m.step == Step::ContactModulus ? std::exp(m.get(at)) : m.get(at)) + ")";
    case StepStatus::Resolution: return what + ": bracket narrower than the resolution, tolerance not met";
    case StepStatus::Exhausted: return what + ": no new candidate left to try, tolerance not met";
    default: return {};
  }
}

std::string model_label(int spheres) { return std::to_string(spheres) + "R"; }

/// Relative margin below a model's crossing limit kept by angularity_range.
constexpr double kLimitMargin = 1e-4;

/// The top of `model`'s ang range under the crossing limit (Settings::rmax_over_rmin > 0).
double crossing_limit(const Settings& s, int model) {
  return max_uncrossable_angularity(model, s.rmax_over_rmin) * (1.0 - kLimitMargin);
}

/// A model calibrated through step (d), for the closing check.
struct Calibrated {
  Parameters best;
  int index = -1;  // its candidate in the history
  double miss = 0.0;  // the largest |psi_k - psi_target_k| over the experiments with a psi target
  std::string psi;    // its psi there, "15.2" (K > 1: "15.2 / 12.9", in the experiments' order)
  int pass = 1;       // the model's pass it ended (revision 2: each model's last completed pass)
};

/// The calibration whose psi is nearest the experiments' (the smallest largest miss), the first of
/// equals (fewer spheres).
std::size_t nearest_psi(const std::vector<Calibrated>& c) {
  std::size_t best = 0;
  for (std::size_t i = 1; i < c.size(); ++i)
    if (c[i].miss < c[best].miss) best = i;
  return best;
}

/// "A" or, for an unnamed experiment, "experiment 2".
std::string experiment_label(const std::vector<Targets>& t, std::size_t k) {
  return t[k].name.empty() ? "experiment " + std::to_string(k + 1) : t[k].name;
}

/// Values in the experiments' order joined by " / ".
std::string joined(const std::vector<double>& values) {
  std::string out;
  for (double v : values) out += (out.empty() ? "" : " / ") + fmt(v);
  return out;
}

/// The experiments' labels joined by " / ".
std::string joined_labels(const std::vector<Targets>& t) {
  std::string out;
  for (std::size_t k = 0; k < t.size(); ++k) out += (k == 0 ? "" : " / ") + experiment_label(t, k);
  return out;
}

/// The step's best candidate: its value (the combined measure with K > 1), spread, replicates and,
/// K > 1, each experiment's (StepOutcome::experiments). One experiment: exactly as before.
void describe_reached(StepOutcome& o, const StepModel& m, const std::vector<Targets>& targets, const Evaluation& ev) {
  const auto sd_of = [&](const ReplicateSummary& r) { return m.step == Step::ContactModulus ? r.sd.E0 : m.measure_sd(r); };
  const auto measure_of = [&](const ExperimentResult& x, const ReplicateSummary& r) {
    return x.early_stop_bound ? *x.early_stop_bound : m.measure(r.mean);
  };
  if (targets.size() == 1) {
    const ReplicateSummary r = summary_of(ev);
    o.reached = m.reported(measure_of(ev, r));
    o.reached_sd = sd_of(r);
    o.reached_replicates = r.n;
    return;
  }
  double sum = 0.0, ss = 0.0;
  o.experiments.clear();
  for (std::size_t k = 0; k < targets.size(); ++k) {
    const ExperimentResult& x = at_experiment(ev, k);
    const ReplicateSummary r = summary_of(x);
    ExperimentReach& e = o.experiments.emplace_back();
    e.target = m.reported(m.target(targets[k]));
    e.reached = m.reported(measure_of(x, r));
    e.reached_sd = sd_of(r);
    e.reached_replicates = r.n;
    sum += measure_of(x, r);
    ss += e.reached_sd * e.reached_sd;
    o.reached_replicates = k == 0 ? r.n : std::min(o.reached_replicates, r.n);
  }
  o.reached = m.reported(sum / static_cast<double>(targets.size()));
  o.reached_sd = std::sqrt(ss / static_cast<double>(targets.size()));
}

/// K > 1, a step that ended without a candidate meeting the tolerance at every experiment: each
/// experiment's value, target and residual at the compromise.
std::string compromise_note(const StepOutcome& o, const StepModel& m, const std::vector<Targets>& targets) {
  std::string n = std::string(step_label(m.step)) + ": no candidate met the tolerance at every experiment; " +
                  "the best compromise (smallest mean error) has";
  for (std::size_t k = 0; k < o.experiments.size(); ++k) {
    const ExperimentReach& e = o.experiments[k];
    const std::string residual = m.step == Step::ContactModulus ? fmt(100.0 * (e.reached / e.target - 1.0)) + " %"
                                                                : fmt(e.reached - e.target);
    n += std::string(k == 0 ? " " : ", ") + fmt(e.reached) + " at " + experiment_label(targets, k) + " (target " +
         fmt(e.target) + ", residual " + residual + ")";
  }
  return n;
}

/// The calibration a pass ended with the candidate `ev` (history entry `index`, parameters `best`):
/// its psi at every experiment with a psi target, and the largest miss there (the closing check's
/// measure, met on all experiments as the steps are).
Calibrated calibration_of(const std::vector<Targets>& experiments, const Evaluation& ev, const Parameters& best,
                          int index, int pass) {
  Calibrated c{best, index, 0.0, {}, pass};
  std::vector<double> psi;
  for (std::size_t k = 0; k < experiments.size(); ++k) {
    if (!experiments[k].psi_deg) continue;
    psi.push_back(summary_of(at_experiment(ev, k)).mean.psi_deg);
    c.miss = std::max(c.miss, std::abs(psi.back() - *experiments[k].psi_deg));
  }
  c.psi = joined(psi);
  return c;
}

/// The closing check's finding for `c` (model `model`), the text the note and the message give:
/// "psi = 15.2 deg (2R), the experiment's 14 deg"; K > 1 names the experiments with a psi target.
std::string psi_finding(const std::vector<Targets>& experiments, const Calibrated& c, const std::string& model) {
  std::vector<double> target;
  std::string where;
  for (std::size_t k = 0; k < experiments.size(); ++k) {
    if (!experiments[k].psi_deg) continue;
    target.push_back(*experiments[k].psi_deg);
    where += (where.empty() ? "" : " / ") + experiment_label(experiments, k);
  }
  return experiments.size() == 1
             ? "psi = " + c.psi + " deg (" + model + "), the experiment's " + joined(target) + " deg"
             : "psi = " + c.psi + " deg (" + model + ") at " + where + ", the experiments' " + joined(target) + " deg";
}

/// Revision 5's spread of step measure `m`: the replicate variance pooled over history[0 .. count) of
/// element model `spheres` (each experiment's replicates a group; early-stopped entries have none).
PooledSpread model_spread(const std::vector<Evaluation>& history, std::size_t count,
                          const std::vector<Targets>& experiments, const StepModel& m, int spheres) {
  PooledSpread p;
  p.model = model_label(spheres);
  for (std::size_t i = 0; i < count; ++i) {
    const Evaluation& ev = history[i];
    if (ev.params.spheres_per_element != spheres) continue;
    bool counted = false;
    for (std::size_t k = 0; k < experiments.size(); ++k) {
      const ExperimentResult& x = at_experiment(ev, k);
      if (x.early_stop_bound) continue;
      const ReplicateSummary r = summary_of(x);
      if (r.n < 2) continue;
      const double sd = m.measure_sd(r);
      p.ss += (r.n - 1) * sd * sd;
      p.dof += r.n - 1;
      counted = true;
    }
    p.candidates += counted;
  }
  return p;
}

/// A history entry's combined measure of step `m` (the mean over the experiments of each one's
/// replicate mean) and its replicates (the fewest at any experiment); n = 0 when it has no value.
std::pair<double, int> combined_measure(const StepModel& m, const Evaluation& ev, std::size_t experiments) {
  double sum = 0.0;
  int n = 0;
  for (std::size_t k = 0; k < experiments; ++k) {
    const ExperimentResult& x = at_experiment(ev, k);
    if (x.early_stop_bound) return {0.0, 0};
    const ReplicateSummary r = summary_of(x);
    if (r.n == 0) return {0.0, 0};
    sum += m.measure(r.mean);
    n = k == 0 ? r.n : std::min(n, r.n);
  }
  return {sum / static_cast<double>(experiments), n};
}

/// Step `m`'s lines among history[0 .. count): groups of element model `spheres`'s candidates with a
/// value that differ only in the step's parameter (a pass's step with its seed, and any reused
/// entries), each group with two or more values of it.
std::vector<std::vector<int>> step_lines(const std::vector<Evaluation>& history, std::size_t count, std::size_t K,
                                         const StepModel& m, int spheres) {
  std::vector<std::pair<Parameters, std::vector<int>>> groups;
  for (int i = 0; i < static_cast<int>(count); ++i) {
    Parameters key = history[i].params;
    if (key.spheres_per_element != spheres || combined_measure(m, history[i], K).second == 0) continue;
    m.set(key, 0.0);
    auto g = std::find_if(groups.begin(), groups.end(), [&](const auto& x) { return x.first == key; });
    if (g == groups.end()) groups.push_back({key, {i}});
    else g->second.push_back(i);
  }
  std::vector<std::vector<int>> lines;
  for (auto& [key, idx] : groups)
    for (int i : idx)
      if (m.get(history[i].params) != m.get(history[idx[0]].params)) {
        lines.push_back(idx);
        break;
      }
  return lines;
}

/// The slope of step `y`'s measure against step `x`'s parameter pooled over `lines` (a common slope,
/// each line its own level: they ran at other values of the other parameters), each mean weighted by
/// its replicates, and the pooled sum of n (u - ubar)^2.
std::pair<double, double> line_slope(const std::vector<std::vector<int>>& lines, const std::vector<Evaluation>& history,
                                     std::size_t K, const StepModel& x, const StepModel& y) {
  double sxx = 0.0, sxy = 0.0;
  for (const std::vector<int>& idx : lines) {
    double w = 0.0, wu = 0.0, wy = 0.0;
    for (int i : idx) {
      const auto [value, n] = combined_measure(y, history[i], K);
      w += n;
      wu += n * x.get(history[i].params);
      wy += n * value;
    }
    for (int i : idx) {
      const auto [value, n] = combined_measure(y, history[i], K);
      const double du = x.get(history[i].params) - wu / w;
      sxx += n * du * du;
      sxy += n * du * (value - wy / w);
    }
  }
  return {sxx > 0.0 ? sxy / sxx : 0.0, sxx};
}

/// Whether step `m`'s slope is known from history[0 .. count) (revision 6's probe): the model's lines
/// give it the trend's sign and |b| > t se(b), at the spread pooled over the model's candidates.
bool slope_resolved(const std::vector<Evaluation>& history, std::size_t count, const std::vector<Targets>& experiments,
                    const StepModel& m, int spheres) {
  const std::size_t K = experiments.size();
  const std::vector<std::vector<int>> lines = step_lines(history, count, K, m, spheres);
  if (lines.empty()) return false;
  const PooledSpread p = model_spread(history, count, experiments, m, spheres);
  if (p.dof == 0) return false;
  const auto [b, sxx] = line_slope(lines, history, K, m, m);
  const double s = std::sqrt(p.ss / p.dof) / std::sqrt(static_cast<double>(K));
  return m.direction * b > 0.0 && std::abs(b) > student_t_975(p.dof) * s / std::sqrt(sxx);
}

/// Revision 5: the intervals of a completed pass's calibrated parameters with the coupling between
/// the steps (dem/calibration.hpp, "Coupled intervals"). `steps` holds the pass's four outcomes in
/// step order; `best` the calibrated candidate (step (d)'s best).
void couple_intervals(StepOutcome* steps, const std::vector<Evaluation>& history,
                      const std::vector<Targets>& experiments, int spheres, int best, bool experiment_noise) {
  if (best < 0 || history[best].early_stop_bound) return;
  const std::size_t K = experiments.size();
  const Evaluation& final_ev = history[best];
  std::array<StepModel, kStepCount> model;
  for (int k = 0; k < kStepCount; ++k) model[k] = model_of(static_cast<Step>(k));
  std::array<std::vector<std::vector<int>>, kStepCount> lines;
  for (int j = 0; j < kStepCount; ++j)
    if (steps[j].status != StepStatus::Fixed) lines[j] = step_lines(history, history.size(), K, model[j], spheres);
  // The pooled within-candidate covariance of the four measures over the model's candidates (each
  // experiment's replicates a group; ln E0 as sd(E0) / E0, as measure_sd), per replicate of the
  // combined measure: / K.
  Eigen::Matrix4d S = Eigen::Matrix4d::Zero();
  int dof = 0;
  for (const Evaluation& ev : history) {
    if (ev.params.spheres_per_element != spheres) continue;
    for (std::size_t k = 0; k < K; ++k) {
      const ExperimentResult& x = at_experiment(ev, k);
      if (x.early_stop_bound || !x.ok || x.replicates.size() < 2) continue;
      const ReplicateSummary r = summarize(x.replicates);
      for (const MacroParameters& rep : x.replicates) {
        Eigen::Vector4d d;
        d << rep.phi_c_deg - r.mean.phi_c_deg, rep.nu0 - r.mean.nu0, (rep.E0 - r.mean.E0) / r.mean.E0,
            rep.phi_peak_deg - r.mean.phi_peak_deg;
        S += d * d.transpose();
      }
      dof += r.n - 1;
    }
  }
  if (dof == 0) return;
  S /= static_cast<double>(dof) * static_cast<double>(K);
  // J(k, j) = d measure_k / d u_j: the pooled within-line slope over step j's lines (a common slope,
  // each line its own level: they were run at other values of the other parameters), each mean
  // weighted by its replicates. A step joins when its slope is resolved (sign and |b| > t se(b)).
  const double t = student_t_975(dof);
  Eigen::Matrix4d J = Eigen::Matrix4d::Zero();
  std::array<double, kStepCount> sxx{};
  std::vector<int> in;
  for (int j = 0; j < kStepCount; ++j) {
    if (lines[j].empty()) continue;
    for (int k = 0; k < kStepCount; ++k) {
      const auto [slope, s_xx] = line_slope(lines[j], history, K, model[j], model[k]);
      J(k, j) = slope;
      sxx[j] = s_xx;
    }
    const double b = J(j, j);
    if (model[j].direction * b > 0.0 && std::abs(b) > t * std::sqrt(S(j, j)) / std::sqrt(sxx[j])) in.push_back(j);
  }
  if (in.empty()) return;
  // The calibrated point measured, its distance from the targets, and the Newton step to them:
  // u^ = u_F + J^-1 (T - y_F), Cov(u^) = J^-1 Sigma J^-T with Sigma = S (1/m + 1/n_F) (the experiment's
  // own sample and the point's replicates), plus each slope's own uncertainty on the diagonal.
  const int q = static_cast<int>(in.size());
  Eigen::MatrixXd Ji(q, q), Sig(q, q);
  Eigen::VectorXd dT(q);
  int n_final = 0;
  for (int a = 0; a < q; ++a) {
    const int k = in[a];
    const auto [y, n] = combined_measure(model[k], final_ev, K);
    n_final = n;
    double target = 0.0;
    for (const Targets& x : experiments) target += model[k].target(x);
    dT(a) = target / static_cast<double>(K) - y;
    for (int c = 0; c < q; ++c) {
      Ji(a, c) = J(k, in[c]);
      Sig(a, c) = S(k, in[c]) * ((experiment_noise ? 1.0 : 0.0) + 1.0 / n);
    }
  }
  const Eigen::MatrixXd inv = Ji.inverse();
  const Eigen::VectorXd du = inv * dT;
  for (int a = 0; a < q; ++a) Sig(a, a) += S(in[a], in[a]) * du(a) * du(a) / sxx[in[a]];
  const Eigen::MatrixXd cov = inv * Sig * inv.transpose();
  std::string names;
  for (int a = 0; a < q; ++a) names += std::string(a == 0 ? "" : ", ") + step_label(static_cast<Step>(in[a]));
  for (int a = 0; a < q; ++a) {
    const int k = in[a];
    if (!(cov(a, a) > 0.0)) continue;
    StepInterval& iv = steps[k].interval;
    const double u_hat = model[k].get(final_ev.params) + du(a);
    iv.available = true;
    iv.replicates = n_final;
    iv.dof = dof;
    iv.spread = std::sqrt(S(k, k));
    iv.slope = J(k, k);
    iv.half_width = t * std::sqrt(cov(a, a));
    iv.effective_replicates = S(k, k) / (J(k, k) * J(k, k) * cov(a, a));
    iv.estimate = model[k].parameter(u_hat);
    iv.low = model[k].parameter(u_hat - iv.half_width);
    iv.high = model[k].parameter(u_hat + iv.half_width);
    iv.method = "95 % joint delta method over the pass's coupled steps (" + names + "): replicate covariance pooled over the " +
                std::to_string(dof) + " dof of the " + model_label(spheres) + " candidates (t = " + fmt(t) +
                "), each slope pooled over its step's lines, " + std::to_string(n_final) + " replicates at the calibrated candidate";
    if (K > 1) iv.method += "; of the mean over " + std::to_string(K) + " experiments";
  }
}

// --- The second pass (revision 2, dem/calibration.hpp's file comment) ---------------------------------

/// The first history entry before `known` with exactly the parameters `p`, or -1.
int evaluated_before(const std::vector<Evaluation>& history, std::size_t known, const Parameters& p) {
  for (std::size_t i = 0; i < known; ++i)
    if (history[i].params == p) return static_cast<int>(i);
  return -1;
}

/// Whether a pass from `from` to `to` moved: the model changed, or a parameter by its step's
/// resolution or more (in the step's coordinate: ln E_c for E_c).
bool moved(const Parameters& from, const Parameters& to) {
  if (from.spheres_per_element != to.spheres_per_element) return true;
  for (int si = 0; si < kStepCount; ++si) {
    const StepModel m = model_of(static_cast<Step>(si));
    if (std::abs(m.get(to) - m.get(from)) >= m.resolution) return true;
  }
  return false;
}

/// Records the calibration `c` ended by a pass: a later pass of the same model replaces its model's.
void record_calibration(std::vector<Calibrated>& calibrated, const Calibrated& c) {
  if (!calibrated.empty() && calibrated.back().best.spheres_per_element == c.best.spheres_per_element) {
    calibrated.back() = c;
  } else {
    calibrated.push_back(c);
  }
}

/// The candidates of `round` to run. One identical to an entry of history[0, known) (an earlier
/// step's or pass's) is not run again: its result joins `search` (StepSearch::add_reused).
std::vector<Parameters> not_yet_evaluated(const std::vector<Parameters>& round, const std::vector<Evaluation>& history,
                                          std::size_t known, const StepModel& m, StepSearch& search) {
  std::vector<Parameters> fresh;
  for (const Parameters& p : round) {
    const int j = evaluated_before(history, known, p);
    if (j < 0) {
      fresh.push_back(p);
    } else {
      search.add_reused(m.get(p), history[j], j);
    }
  }
  return fresh;
}

/// "second pass", "third pass", "fourth pass", "pass 5", ...
std::string pass_name(int pass) {
  switch (pass) {
    case 2: return "second pass";
    case 3: return "third pass";
    case 4: return "fourth pass";
    default: return "pass " + std::to_string(pass);
  }
}

/// After step (d) of pass `pass`: whether the four steps run again, and the note saying why or why
/// not (empty: pass 1 met phi_c, nothing to say).
struct PassCheck {
  bool again = false;
  std::string note;
};

/// Where the calibrated candidate's phi_c stands against step (a)'s targets (dem/calibration.hpp,
/// several experiments: the second pass). `within`: step (a)'s own test, at every experiment when
/// step (a) met every experiment, else (step (a) ended at a compromise) on the combined error, the
/// mean of phi_c_k - target_k, which is what step (a)'s search aimed at; one experiment: |phi_c -
/// target| <= tolerance either way. `error`: the combined error (its sign says on which side).
struct PhiCCheck {
  bool within = false;
  double error = 0.0;
  std::string found;   // "phi_c = 31.2 deg after phi_mu -> phi_peak" (K > 1: "31.2 / 29.8 deg at A / B")
  std::string target;  // "target 30 +- 1 deg" (K > 1: "targets 30 / 30 +- 1 deg")
};

PhiCCheck check_phi_c(const Settings& s, const std::vector<Targets>& t, const StepOutcome& a, const Evaluation& best) {
  PhiCCheck c;
  std::vector<double> phi_c, target;
  bool all_within = true;
  double sum = 0.0;
  for (std::size_t k = 0; k < t.size(); ++k) {
    phi_c.push_back(summary_of(at_experiment(best, k)).mean.phi_c_deg);
    target.push_back(t[k].phi_c_deg);
    const double e = phi_c.back() - target.back();
    all_within = all_within && std::abs(e) <= s.tolerance_phi_c_deg;
    sum += e;
  }
  c.error = sum / static_cast<double>(t.size());
  c.within = a.status == StepStatus::Converged ? all_within : std::abs(c.error) <= s.tolerance_phi_c_deg;
  const std::string tol = " +- " + fmt(s.tolerance_phi_c_deg) + " deg";
  if (t.size() == 1) {
    c.found = "phi_c = " + fmt(phi_c[0]) + " deg after phi_mu -> phi_peak";
    c.target = "target " + fmt(target[0]) + tol;
  } else {
    c.found = "phi_c = " + joined(phi_c) + " deg at " + joined_labels(t) + " after phi_mu -> phi_peak";
    c.target = "targets " + joined(target) + tol;
    if (a.status != StepStatus::Converged) c.target += ", on their mean (step (a) met no candidate at every experiment)";
  }
  return c;
}

/// `a`: the pass's step (a) outcome; `from`, `to`: the pass's starting and calibrated values; `best`:
/// the calibrated candidate.
PassCheck check_pass(const Settings& s, const std::vector<Targets>& t, int pass, const StepOutcome& a,
                     const Parameters& from, const Parameters& to, const Evaluation& best) {
  PassCheck c;
  const PhiCCheck phi_c = check_phi_c(s, t, a, best);
  if (phi_c.within) {
    if (pass > 1)
      c.note = phi_c.found + " of pass " + std::to_string(pass) + " (" + phi_c.target + "): within the tolerance";
    return c;
  }
  const std::string no = ": no " + pass_name(pass + 1) + ", ";
  if (a.status == StepStatus::Fixed) {
    c.note = phi_c.found + " (" + phi_c.target + ")" + no + "ang is fixed by its range";
    return c;
  }
  // Step (a)'s value: the combined one, and with K > 1 each experiment's.
  std::vector<double> reached;
  for (const ExperimentReach& e : a.experiments) reached.push_back(e.reached);
  const std::string off =
      phi_c.found + " (step (a) reached " + (reached.empty() ? fmt(a.reached) : joined(reached)) + "; " + phi_c.target + ")";
  if (a.status == StepStatus::OutOfRange && phi_c.error * (a.reached - a.target) > 0.0) {
    // Still beyond the ang range step (a) ended at (on the combined error, which its search used):
    // its next search would end there at once.
    c.note = off + no + "phi_c still lies beyond the ang range";
  } else if (!moved(from, to)) {
    c.note = off + no + "the parameters stopped moving (pass " + std::to_string(pass) +
             " changed each by less than its step's resolution)";
  } else if (pass >= s.max_passes) {
    c.note = off + no + "at most " + std::to_string(s.max_passes) +
             (s.max_passes == 1 ? " pass" : " passes") + " per model";
  } else {
    c.again = true;
    c.note = off + ": " + pass_name(pass + 1) + " of the four steps from these values";
  }
  return c;
}

/// The model's label with its pass when that is not the first: "2R", "2R pass 2".
std::string model_pass_label(int spheres, int pass) {
  return model_label(spheres) + (pass > 1 ? " pass " + std::to_string(pass) : "");
}

}  // namespace

std::optional<Range> angularity_range(const Settings& s, int model) {
  Range r = s.angularity;
  if (s.revision < 1 || !(s.rmax_over_rmin > 0.0)) return r;
  const double limit = crossing_limit(s, model);
  if (r.min > limit) return std::nullopt;
  r.max = std::min(r.max, limit);
  return r;
}

ReplicateSummary summarize(const std::vector<MacroParameters>& macros) {
  ReplicateSummary r;
  r.n = static_cast<int>(macros.size());
  if (r.n == 0) return r;
  const auto each = [&](auto field) {
    double sum = 0.0;
    for (const MacroParameters& m : macros) sum += m.*field;
    const double mean = sum / r.n;
    double ss = 0.0;
    for (const MacroParameters& m : macros) ss += (m.*field - mean) * (m.*field - mean);
    r.mean.*field = mean;
    r.sd.*field = r.n >= 2 ? std::sqrt(ss / (r.n - 1)) : 0.0;
  };
  each(&MacroParameters::E0);
  each(&MacroParameters::nu0);
  each(&MacroParameters::phi_peak_deg);
  each(&MacroParameters::phi_c_deg);
  each(&MacroParameters::psi_deg);
  each(&MacroParameters::eps1_at_peak);
  return r;
}

ReplicateSummary summary_of(const ExperimentResult& e) {
  if (!e.ok || e.early_stop_bound) return {};
  if (!e.replicates.empty()) return summarize(e.replicates);
  return summarize({e.macro});
}

double student_t_975(int dof) {
  // t(0.975, dof) for dof 1..30 (standard tables); beyond, the Cornish-Fisher expansion about
  // z = 1.959964 (error < 1e-4 from 30 on).
  static constexpr double kTable[] = {12.7062, 4.3027, 3.1824, 2.7764, 2.5706, 2.4469, 2.3646, 2.3060,
                                      2.2622,  2.2281, 2.2010, 2.1788, 2.1604, 2.1448, 2.1314, 2.1199,
                                      2.1098,  2.1009, 2.0930, 2.0860, 2.0796, 2.0739, 2.0687, 2.0639,
                                      2.0595,  2.0555, 2.0518, 2.0484, 2.0452, 2.0423};
  if (dof < 1) throw std::invalid_argument("student_t_975: dof = " + std::to_string(dof) + ": allowed >= 1");
  if (dof <= 30) return kTable[dof - 1];
  const double z = 1.959964, v = dof;
  return z + (z * z * z + z) / (4 * v) + (5 * std::pow(z, 5) + 16 * z * z * z + 3 * z) / (96 * v * v);
}

const char* step_label(Step step) {
  switch (step) {
    case Step::Angularity: return "ang -> phi_c";
    case Step::StiffnessRatio: return "alpha -> nu0";
    case Step::ContactModulus: return "E_c -> E0";
    case Step::Friction: return "phi_mu -> phi_peak";
  }
  return "?";
}

const char* step_status_name(StepStatus status) {
  switch (status) {
    case StepStatus::Running: return "running";
    case StepStatus::Converged: return "converged";
    case StepStatus::Resolution: return "resolution";
    case StepStatus::OutOfRange: return "out of range";
    case StepStatus::Exhausted: return "no new candidate";
    case StepStatus::Budget: return "budget spent";
    case StepStatus::Fixed: return "fixed";
  }
  return "?";
}

void Settings::validate() const {
  detail::require(candidates_per_round >= 1 && candidates_per_round <= kMaxCandidatesPerRound,
                  "settings.candidates_per_round", candidates_per_round, "1.." + std::to_string(kMaxCandidatesPerRound));
  detail::require(budget >= 1 && budget <= kMaxBudget, "settings.budget", budget, "1.." + std::to_string(kMaxBudget));
  detail::require(replicates >= 1 && replicates <= kMaxReplicates, "settings.replicates", replicates,
                  "1.." + std::to_string(kMaxReplicates));
  const auto tolerance = [](const char* field, double v, double max) {
    detail::require(std::isfinite(v) && v > 0 && v <= max, field, v, "(0, " + shown_number(max) + "]");
  };
  tolerance("settings.tolerance_phi_c_deg", tolerance_phi_c_deg, kMaxToleranceDeg);
  tolerance("settings.tolerance_nu0", tolerance_nu0, kMaxToleranceNu0);
  tolerance("settings.tolerance_e0", tolerance_E0, kMaxToleranceE0);
  tolerance("settings.tolerance_phi_peak_deg", tolerance_phi_peak_deg, kMaxToleranceDeg);
  tolerance("settings.tolerance_psi_deg", tolerance_psi_deg, kMaxToleranceDeg);
  detail::require(revision >= 0 && revision <= kRevision, "settings.planner_revision", revision,
                  "0.." + std::to_string(kRevision));
  detail::require(max_passes >= 1 && max_passes <= kMaxPasses, "settings.max_passes", max_passes,
                  "1.." + std::to_string(kMaxPasses));
  detail::require(rmax_over_rmin == 0.0 || (std::isfinite(rmax_over_rmin) && rmax_over_rmin >= 1.0),
                  "sample.rmax_over_rmin", rmax_over_rmin, "0 (no crossing limit) or >= 1");
  require_range("settings.angularity", angularity, kAngularityLimits.min, kAngularityLimits.max);
  require_range("settings.stiffness_ratio", stiffness_ratio, kStiffnessRatioLimits.min, kStiffnessRatioLimits.max);
  require_range("settings.contact_modulus_pa", contact_modulus, kContactModulusLimits.min, kContactModulusLimits.max);
  require_range("settings.friction_deg", friction_deg, kFrictionLimits.min, kFrictionLimits.max);
}

Targets targets_from(const MacroParameters& m) {
  Targets t;
  t.phi_c_deg = m.phi_c_deg;
  t.nu0 = m.nu0;
  t.E0 = m.E0;
  t.phi_peak_deg = m.phi_peak_deg;
  t.psi_deg = m.psi_deg;
  return t;
}

JobSpec candidate_spec(const JobSpec& base, const Parameters& p, int replicate) {
  JobSpec s = base;
  s.sample.seed = base.sample.seed + static_cast<std::uint64_t>(replicate);
  s.kind = JobKind::Triaxial;
  s.sample.spheres_per_element = p.spheres_per_element;
  s.sample.angularity = p.angularity;
  s.material.stiffness_ratio = p.stiffness_ratio;
  s.material.contact_modulus = p.contact_modulus;
  s.material.friction_deg = p.friction_deg;
  s.bounds.reset();
  s.bounds_given = false;
  return s;
}

Parameters parameters_of(const JobSpec& s) {
  Parameters p;
  p.spheres_per_element = s.sample.spheres_per_element;
  p.angularity = s.sample.angularity;
  p.stiffness_ratio = s.material.stiffness_ratio;
  p.contact_modulus = s.material.contact_modulus;
  p.friction_deg = s.material.friction_deg;
  return p;
}

const ExperimentResult& at_experiment(const Evaluation& ev, std::size_t k) {
  if (k == 0) return ev;
  if (k > ev.other_experiments.size())
    throw std::invalid_argument("calibration history entry has no result for experiment " + std::to_string(k + 1));
  return ev.other_experiments[k - 1];
}

Plan plan(const Settings& settings, const Targets& targets, const Parameters& start,
          const std::vector<Evaluation>& history) {
  return plan(settings, std::vector<Targets>{targets}, start, history);
}

Plan plan(const Settings& settings, const std::vector<Targets>& experiments, const Parameters& start,
          const std::vector<Evaluation>& history) {
  settings.validate();
  const int experiment_count = static_cast<int>(experiments.size());
  detail::require(experiment_count >= 1 && experiment_count <= kMaxExperiments, "experiments", experiment_count,
                  "1.." + std::to_string(kMaxExperiments));
  for (std::size_t k = 0; k < experiments.size(); ++k) {
    const Targets& targets = experiments[k];
    // One experiment: the fields as before ("target nu0"); several: which one ("experiments[1] target nu0").
    const std::string at = experiments.size() == 1 ? "" : "experiments[" + std::to_string(k) + "] ";
    detail::require(std::isfinite(targets.phi_c_deg) && targets.phi_c_deg > 0 && targets.phi_c_deg < 90,
                    at + "target phi_c_deg", targets.phi_c_deg, "(0, 90)");
    detail::require(std::isfinite(targets.nu0) && targets.nu0 > -1 && targets.nu0 < 0.5, at + "target nu0",
                    targets.nu0, "(-1, 0.5)");
    detail::require(std::isfinite(targets.E0) && targets.E0 > 0, at + "target E0", targets.E0, "> 0 and finite");
    detail::require(std::isfinite(targets.phi_peak_deg) && targets.phi_peak_deg > 0 && targets.phi_peak_deg < 90,
                    at + "target phi_peak_deg", targets.phi_peak_deg, "(0, 90)");
    if (targets.psi_deg)
      detail::require(std::isfinite(*targets.psi_deg) && *targets.psi_deg > -90 && *targets.psi_deg < 90,
                      at + "target psi_deg", *targets.psi_deg, "(-90, 90)");
  }
  detail::require(start.spheres_per_element == 2 || start.spheres_per_element == 3, "model (spheres per element)",
                  start.spheres_per_element, "2 (2R) or 3 (3R)");
  if (!angularity_range(settings, start.spheres_per_element))
    detail::require(false, "settings.angularity.min", settings.angularity.min,
                    "<= " + fmt(crossing_limit(settings, start.spheres_per_element)) + " (" +
                        model_label(start.spheres_per_element) + "'s crossing limit at R_max/R_min = " +
                        fmt(settings.rmax_over_rmin) + ")");

  Plan out;
  out.evaluated = static_cast<int>(history.size());
  // Each candidate is run at every experiment, each replicate too.
  const int jobs_per_candidate = settings.replicates * experiment_count;
  out.runs = out.evaluated * jobs_per_candidate;
  Parameters cur = start;
  int best_index = -1;  // history entry holding `cur`, once one does
  std::size_t pos = 0;
  bool any_psi = false;
  for (const Targets& t : experiments) any_psi = any_psi || t.psi_deg.has_value();
  const bool closing_check = settings.revision >= 1 && any_psi;
  // Revision 2: the second pass, with reuse of evaluated candidates and of the steps' slopes.
  const bool passes = settings.revision >= 2;
  // The calibrations ended by a pass so far, one per model, with their psi (the closing check's and
  // the fall back's record).
  std::vector<Calibrated> calibrated;
  std::string closing;  // what the closing check found, for the message
  int pass = 1;                           // of the running model
  Parameters pass_start = start;          // the running pass's starting values
  std::array<double, kStepCount> slopes{};  // each step's measured slope in an earlier pass of the model
  // Revision 4: each step's fitted line in the model's latest earlier pass that fitted one, for an
  // interval when the step's own points give none.
  std::array<std::optional<SlopeFit>, kStepCount> fits{};
  const bool borrow_lines = settings.revision >= 4;
  // Revision 5: each interval's replicate spread pooled over every candidate of the running model.
  const bool pool_model = settings.revision >= 5;
  // Revision 6: one more candidate for a step that would end on one without a known slope.
  const bool probe_slopes = settings.revision >= 6;
  StepOutcome step_a;                     // the running pass's step (a), once it ended

  // The campaign ends during a model after the first, or a pass after the first (budget, or a step
  // whose candidates all failed): its result is the best completed calibration before.
  const auto fall_back = [&](const std::string& why) {
    const Calibrated& c = any_psi ? calibrated[nearest_psi(calibrated)] : calibrated.back();
    out.done = true;
    out.best = c.best;
    out.best_index = c.index;
    std::string which = model_label(c.best.spheres_per_element);
    if (c.pass > 1 || c.best.spheres_per_element == cur.spheres_per_element) which += " pass " + std::to_string(c.pass);
    out.message = why + "; the result is the " + which + " calibration";
    if (any_psi) out.message += " (psi " + c.psi + " deg)";
    return out;
  };

  for (;;) {  // one pass of the four steps; each element model has one or more (the second pass)
    Settings eff = settings;  // the model's ang range: below its crossing limit
    eff.angularity = *angularity_range(settings, cur.spheres_per_element);
    for (int si = 0; si < kStepCount; ++si) {
      const Step step = static_cast<Step>(si);
      StepModel m = model_of(step);
      if (pass > 1 && slopes[si] > 0.0) m.prior_slope = slopes[si];
      StepSearch search(eff, experiments, m);
      StepOutcome outcome;
      outcome.step = step;
      outcome.pass = pass;
      outcome.target = m.reported(search.target());
      if (const Range r = m.range(eff); r.max == r.min) {
        // A fixed parameter: set, no search. The previous best was evaluated with another value.
        if (m.get(cur) != r.min) {
          m.set(cur, r.min);
          best_index = -1;
        }
        outcome.status = StepStatus::Fixed;
        outcome.best = cur;
        outcome.best_index = best_index;
        if (best_index >= 0) describe_reached(outcome, m, experiments, history[best_index]);
        outcome.interval.method = "no interval (fixed by its range)";
        outcome.note = std::string(step_label(step)) + ": fixed by its range";
        if (step == Step::Angularity) step_a = outcome;
        out.steps.push_back(outcome);
        continue;
      }
      // The previous step's best candidate is this step's first point: same parameters, no new job.
      if (best_index >= 0) search.add(m.get(cur), history[best_index], best_index);
      out.step = step;
      out.bounds_from = step == Step::ContactModulus ? best_index : -1;
      for (;;) {
        const bool can_switch =
            step == Step::Angularity && settings.switch_to_3r && cur.spheres_per_element == 2;
        const std::optional<Range> range_3r = angularity_range(settings, 3);
        // Revision 6: a step that would end on one candidate without a slope known from the model's
        // lines so far (history[0 .. pos): what the live planner knew) gets one more, budget allowing.
        const bool probe = probe_slopes && settings.replicates >= 2 &&
                           static_cast<std::size_t>(settings.budget / jobs_per_candidate) > pos &&
                           !slope_resolved(history, pos, experiments, m, cur.spheres_per_element);
        const Decision d = search.decide(m.get(cur), can_switch && range_3r.has_value(), probe);
        if (d.finished && d.switch_model) {
          outcome.note = "2R cannot reach phi_c = " + fmt(search.target()) + " deg in ang [" +
                         fmt(settings.angularity.min) + ", " + fmt(settings.angularity.max) + "]: switched to 3R";
          if (range_3r->max < settings.angularity.max)
            outcome.note += " (ang within its crossing limit: [" + fmt(range_3r->min) + ", " + fmt(range_3r->max) + "])";
          if (const Point* b = search.best()) m.set(cur, b->u);
          cur.spheres_per_element = 3;
          eff.angularity = *range_3r;
          slopes = {};        // 2R's: not a prior for 3R's searches
          fits = {};
          m = model_of(step);
          search = StepSearch(eff, experiments, m);
          continue;
        }
        const Point* b = search.best();
        if (b) {
          // Every point is a history entry (the seeded one too): its parameters exactly.
          outcome.best = history[b->index].params;
          outcome.best_index = b->index;
          describe_reached(outcome, m, experiments, history[b->index]);
          const SlopeFit* earlier = borrow_lines && pass > 1 && fits[si] ? &*fits[si] : nullptr;
          SlopeFit measured;
          const PooledSpread pooled = model_spread(history, history.size(), experiments, m, cur.spheres_per_element);
          outcome.interval = search.interval(*b, earlier, &measured, pool_model ? &pooled : nullptr);
          measured.pass = pass;
          if (d.finished && borrow_lines && measured.sxx > 0.0) fits[si] = measured;
          if (b->bounded)
            outcome.note = std::string(step_label(step)) + ": every candidate was stopped early above the target; " +
                           "the best is known only to reach >= " + fmt(outcome.reached);
        } else {
          outcome.best = cur;
        }
        if (d.finished) {
          outcome.status = d.status;
          if (!b) {
            outcome.note = std::string(step_label(step)) + ": every candidate failed";
            out.steps.push_back(outcome);
            if (!calibrated.empty()) return fall_back(model_pass_label(cur.spheres_per_element, pass) + " " + outcome.note);
            out.done = true;
            out.failed = true;
            out.best = cur;
            out.best_index = best_index;
            out.message = outcome.note;
            return out;
          }
          std::string n = step_note(m, d.status, outcome.best, search.target());
          if (experiments.size() > 1 && d.status != StepStatus::Converged && !b->bounded)
            n += (n.empty() ? "" : "; ") + compromise_note(outcome, m, experiments);
          if (can_switch && !range_3r && d.status == StepStatus::OutOfRange)
            n += "; no switch to 3R: its crossing limit ang <= " + fmt(crossing_limit(settings, 3)) +
                 " lies below the range";
          if (!n.empty()) outcome.note = outcome.note.empty() ? n : outcome.note + "; " + n;
          cur = outcome.best;
          best_index = outcome.best_index;
          if (const double slope = search.measured_slope(); slope > 0.0) slopes[si] = slope;
          if (step == Step::Angularity) step_a = outcome;
          out.steps.push_back(outcome);
          break;
        }
        // The next round, within the budget.
        std::vector<Parameters> round;
        for (double u : d.next_u) {
          Parameters p = cur;
          m.set(p, u);
          round.push_back(p);
        }
        if (passes) {
          // Candidates already evaluated join the search without a job; with their results known,
          // the round is planned again.
          const std::size_t proposed = round.size();
          round = not_yet_evaluated(round, history, pos, m, search);
          if (round.size() < proposed) continue;
        }
        // The budget counts jobs: each candidate takes settings.replicates at every experiment.
        const std::size_t affordable = static_cast<std::size_t>(settings.budget / jobs_per_candidate);
        const std::size_t left = affordable - std::min(pos, affordable);
        if (round.size() > left) round.resize(left);
        if (round.empty()) {
          outcome.status = StepStatus::Budget;
          if (b) {
            cur = outcome.best;
            best_index = outcome.best_index;
          }
          out.steps.push_back(outcome);
          const std::string why = "budget of " + std::to_string(settings.budget) + " jobs spent in step " + step_label(step);
          if (!calibrated.empty()) return fall_back(why + " of " + model_pass_label(cur.spheres_per_element, pass));
          out.done = true;
          out.best = cur;
          out.best_index = best_index;
          out.message = why;
          return out;
        }
        // Replay: the history must hold this round, in this order.
        std::size_t taken = 0;
        for (; taken < round.size() && pos < history.size(); ++taken, ++pos) {
          const Evaluation& ev = history[pos];
          if (ev.other_experiments.size() + 1 != experiments.size())
            throw std::invalid_argument("calibration history entry " + std::to_string(pos) + " has results for " +
                                        std::to_string(ev.other_experiments.size() + 1) + " experiments; the campaign has " +
                                        std::to_string(experiments.size()));
          if (ev.step != step || !(ev.params == round[taken]))
            throw std::invalid_argument("calibration history entry " + std::to_string(pos) + " (" +
                                        step_label(ev.step) + ") is not the candidate this planner proposes there (" +
                                        step_label(step) + ")");
          if (ev.early_stop_bound && (!settings.early_stop || ev.step != Step::Friction))
            throw std::invalid_argument("calibration history entry " + std::to_string(pos) + " (" +
                                        step_label(ev.step) + ") was stopped early, which this planner " +
                                        (settings.early_stop ? "does only in step (d)" : "does not: early stop is off"));
          search.add(m.get(ev.params), ev, static_cast<int>(pos));
        }
        if (taken < round.size()) {
          out.candidates.assign(round.begin() + static_cast<long>(taken), round.end());
          outcome.status = StepStatus::Running;
          out.steps.push_back(outcome);
          out.best = b ? outcome.best : cur;
          out.best_index = b ? outcome.best_index : best_index;
          return out;
        }
      }
    }
    // The pass has ended: its calibration, then the second pass's check (file comment).
    if (pool_model && out.steps.size() >= kStepCount)
      couple_intervals(&out.steps[out.steps.size() - kStepCount], history, experiments, cur.spheres_per_element,
                       best_index, settings.revision >= 3);
    std::string& note = out.steps.back().note;
    const auto add_note = [&](const std::string& n) { note = note.empty() ? n : note + "; " + n; };
    // Only when every step (d) point was stopped early is the best a bound: no phi_c, no psi.
    const bool stopped_best = best_index >= 0 && history[best_index].early_stop_bound.has_value();
    if ((passes || closing_check) && best_index >= 0 && !stopped_best)
      record_calibration(calibrated, calibration_of(experiments, history[best_index], cur, best_index, pass));
    if (passes && stopped_best) add_note("no second-pass check: the calibrated candidate was stopped early (no phi_c)");
    if (passes && best_index >= 0 && !stopped_best) {
      const PassCheck again = check_pass(settings, experiments, pass, step_a, pass_start, cur, history[best_index]);
      if (!again.note.empty()) add_note(again.note);
      if (again.again) {
        ++pass;
        pass_start = cur;
        continue;
      }
    }
    if (!closing_check) break;
    // The closing check (file comment): psi of the calibrated candidate against the experiment's.
    const std::string model = model_label(cur.spheres_per_element);
    if (best_index < 0) {
      add_note("psi not checked: no candidate was run with the calibrated parameters");
      closing = "psi not checked (no candidate run with the calibrated parameters)";
      break;
    }
    if (stopped_best) {
      add_note("psi not checked: the calibrated candidate was stopped early (no full curve)");
      closing = "psi not checked (the calibrated candidate was stopped early)";
      break;
    }
    const std::string found = psi_finding(experiments, calibrated.back(), model);
    if (calibrated.back().miss <= settings.tolerance_psi_deg) {
      add_note(found + ": within the tolerance of " + fmt(settings.tolerance_psi_deg) + " deg");
      closing = found + ": within " + fmt(settings.tolerance_psi_deg) + " deg";
      break;
    }
    const std::string outside = found + ": outside the tolerance of " + fmt(settings.tolerance_psi_deg) + " deg";
    const int next = cur.spheres_per_element + 1;
    const std::optional<Range> next_range =
        next <= Settings::kLastModel ? angularity_range(settings, next) : std::nullopt;
    std::string why_not;
    if (!settings.switch_to_3r) {
      why_not = "no model switch (model switches are off)";
    } else if (next > Settings::kLastModel) {
      why_not = model + " is the last model";
    } else if (!next_range) {
      why_not = "no switch to " + model_label(next) + ": its crossing limit ang <= " +
                fmt(crossing_limit(settings, next)) + " lies below the range";
    }
    if (!why_not.empty()) {
      add_note(outside + "; " + why_not);
      const Calibrated& c = calibrated[nearest_psi(calibrated)];
      closing = outside + "; " + why_not;
      if (c.index != best_index) {
        cur = c.best;
        best_index = c.index;
        closing += "; the result is the " + model_label(c.best.spheres_per_element) + " calibration (psi " + c.psi +
                   " deg, the nearest)";
      }
      break;
    }
    add_note(outside + ": switched to " + model_label(next) + ", all four steps again");
    cur.spheres_per_element = next;
    cur.angularity = std::clamp(cur.angularity, next_range->min, next_range->max);
    best_index = -1;
    pass = 1;  // the new model's first pass, without the old model's slopes
    pass_start = cur;
    slopes = {};
    fits = {};
  }
  if (pos != history.size())
    throw std::invalid_argument("calibration history has " + std::to_string(history.size() - pos) +
                                " entries after the last step");
  out.done = true;
  out.best = cur;
  out.best_index = best_index;
  out.bounds_from = -1;
  out.message = "calibrated in " + std::to_string(out.runs) + " jobs";
  if (!closing.empty()) out.message += "; " + closing;
  return out;
}

}  // namespace dem::calibration
