#include "progress.hpp"

#include <unistd.h>

#include <algorithm>
#include <cmath>

namespace demctl {

namespace {
constexpr std::chrono::milliseconds kTtyInterval{200};
constexpr std::chrono::seconds kLogInterval{10};
}  // namespace

ProgressLine::ProgressLine(std::FILE* out, bool tty)
    : out_(out), tty_(tty), ref_time_(Clock::now()), last_print_(Clock::now()) {}

ProgressLine ProgressLine::for_stderr() { return ProgressLine(stderr, ::isatty(::fileno(stderr)) == 1); }

void ProgressLine::begin_stage(const std::string& label) {
  stage_ = label;
  phase_.clear();
  last_fraction_ = 0.0;
  ref_time_ = Clock::now();
  ref_fraction_ = 0.0;
  printed_ = false;
}

std::string ProgressLine::format_duration(double seconds) {
  if (!(seconds >= 0.0) || !std::isfinite(seconds)) return "?";
  const long s = std::lround(seconds);
  char buf[32];
  if (s >= 3600) {
    std::snprintf(buf, sizeof buf, "%ldh%02ldm", s / 3600, (s % 3600) / 60);
  } else if (s >= 60) {
    std::snprintf(buf, sizeof buf, "%ldm%02lds", s / 60, s % 60);
  } else {
    std::snprintf(buf, sizeof buf, "%lds", s);
  }
  return buf;
}

std::string ProgressLine::format(const std::string& stage, const dem::Progress& p, double eta_seconds) {
  // What a stabilisation waits on, and how far it is: without it a line can show the same fraction for
  // hours. Such a phase gets no ETA: its length is not known in advance (one stabilisation can be most
  // of a run), and an extrapolation of the fraction done would be made up.
  const bool waiting = p.unbalanced_max > 0.0;
  char unbalanced[96] = "";
  if (waiting)
    std::snprintf(unbalanced, sizeof unbalanced, ", unbalanced %.2g (stable < %.2g, now %.2gx that)", p.unbalanced,
                  p.unbalanced_max, p.unbalanced / p.unbalanced_max);
  const std::string eta = waiting ? "no ETA until stable" : "ETA " + format_duration(eta_seconds);
  char buf[384];
  std::snprintf(buf, sizeof buf, "[%s] %s: n = %.4f, mean stress = %.3g kPa%s, %3.0f%%, step %ld, %s", stage.c_str(),
                p.phase.c_str(), p.porosity, p.mean_stress / 1e3, unbalanced, 100.0 * p.fraction, p.step, eta.c_str());
  return buf;
}

std::string ProgressLine::format_shear(const std::string& stage, const dem::TriaxialSample& s, double fraction,
                                       double eta_seconds) {
  char buf[256];
  std::snprintf(buf, sizeof buf, "[%s] eps1 = %.2f %%, q = %.4g kPa, eps_v = %+.3f %%, n = %.4f, %3.0f%%, ETA %s",
                stage.c_str(), 100.0 * s.eps1, s.q / 1e3, 100.0 * s.eps_v, s.porosity, 100.0 * fraction,
                format_duration(eta_seconds).c_str());
  return buf;
}

double ProgressLine::advance(double fraction, Clock::time_point now) {
  // The ETA extrapolates the rate of the fraction done since the reference point: the start of the
  // stage, or the last time the fraction went back by more than kRestartDrop. Each reset used to
  // follow any step back, and the samples of a batch arriving after the latest progress kept the
  // shear's ETA at "?" in `demctl watch`.
  if (fraction < last_fraction_ - kRestartDrop) {
    ref_time_ = now;
    ref_fraction_ = fraction;
  } else {
    fraction = std::max(fraction, last_fraction_);  // a report a little behind: keep the rate
  }
  last_fraction_ = fraction;
  const double elapsed = std::chrono::duration<double>(now - ref_time_).count();
  const double gained = fraction - ref_fraction_;
  return (gained > 1e-3 && elapsed > 0.5) ? elapsed * (1.0 - fraction) / gained : -1.0;
}

void ProgressLine::update(const dem::Progress& p) {
  phase_ = p.phase;
  const double eta = advance(p.fraction, Clock::now());
  if (due()) show(format(stage_, p, eta));
}

void ProgressLine::update_shear(const dem::TriaxialSample& now, double fraction) {
  const double eta = advance(fraction, Clock::now());
  if (due()) show(format_shear(stage_, now, fraction, eta));
}

bool ProgressLine::due() {
  const Clock::time_point now = Clock::now();
  const auto interval = tty_ ? std::chrono::duration_cast<Clock::duration>(kTtyInterval)
                             : std::chrono::duration_cast<Clock::duration>(kLogInterval);
  if (printed_ && now - last_print_ < interval) return false;
  last_print_ = now;
  printed_ = true;
  return true;
}

void ProgressLine::show(const std::string& line) {
  if (tty_) {
    std::fprintf(out_, "\r%s\033[K", line.c_str());
    line_open_ = true;
  } else {
    std::fprintf(out_, "%s\n", line.c_str());
  }
  std::fflush(out_);
}

dem::ProgressFn ProgressLine::callback() {
  return [this](const dem::Progress& p) { update(p); };
}

dem::JobEvents ProgressLine::job_events() {
  dem::JobEvents e;
  e.on_stage = [this](const std::string& label) {
    finish();
    begin_stage(label);
  };
  e.on_progress = callback();
  e.on_shear = [this](const dem::TriaxialSample& now, double fraction) { update_shear(now, fraction); };
  return e;
}

void ProgressLine::finish() {
  if (line_open_) {
    std::fputc('\n', out_);
    std::fflush(out_);
    line_open_ = false;
  }
  printed_ = false;
}

}  // namespace demctl
