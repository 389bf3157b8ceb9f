#pragma once
// The terminal progress line of `demctl run`: stage, protocol phase, porosity, mean wall stress [kPa]
// (or, in the shear, eps1, q and eps_v), fraction done and an ETA, from the protocols' dem::ProgressFn callbacks.
//
// On a terminal (stderr is a TTY) one line is rewritten in place (carriage return), at most ~5 times a
// second; otherwise (a log file, a pipe) a plain line is printed at most every 10 s.
#include <chrono>
#include <cstdio>
#include <string>

#include "dem/job.hpp"
#include "dem/sample_preparation.hpp"

namespace demctl {

class ProgressLine {
 public:
  using Clock = std::chrono::steady_clock;

  /// `out` is where the line goes (stderr); `tty` whether it is a terminal.
  ProgressLine(std::FILE* out, bool tty);
  /// For stderr: tty = isatty(fileno(stderr)).
  static ProgressLine for_stderr();

  /// Starts a stage of the run ("1/3 porosity bounds"); resets the ETA.
  void begin_stage(const std::string& label);
  /// A callback of the current stage's protocol.
  void update(const dem::Progress& p);
  /// A callback suitable for the protocols (keeps a reference to this object).
  dem::ProgressFn callback();
  /// The shear of a triaxial test: eps1, q, eps_v, fraction of the final strain.
  void update_shear(const dem::TriaxialSample& now, double fraction);
  /// Events of a whole job: each stage begins a new line.
  dem::JobEvents job_events();
  /// Ends the line on a terminal (newline), so later output starts on a clean line.
  void finish();

  /// The text of one progress line (no carriage return), for tests and logs.
  static std::string format(const std::string& stage, const dem::Progress& p, double eta_seconds);
  static std::string format_shear(const std::string& stage, const dem::TriaxialSample& now, double fraction,
                                  double eta_seconds);
  /// "1h02m", "3m05s", "12s", or "?" when unknown (eta < 0).
  static std::string format_duration(double seconds);

  /// Records the fraction done at `now` and returns the ETA [s] (-1: unknown yet). A fraction below
  /// the last by more than kRestartDrop restarts the reference (a protocol that restarts its count);
  /// a smaller step back is a report out of order (`demctl watch` gets a batch's older samples after
  /// the newest progress) and leaves the reference as it is.
  double advance(double fraction, Clock::time_point now);
  static constexpr double kRestartDrop = 0.05;

 private:
  bool due();                       // time to print again?
  void show(const std::string& line);
  std::FILE* out_;
  bool tty_;
  std::string stage_;
  std::string phase_;
  double last_fraction_ = 0.0;
  Clock::time_point ref_time_;  // ETA reference: time and fraction at the stage start
  double ref_fraction_ = 0.0;
  Clock::time_point last_print_;
  bool printed_ = false;    // something printed since the last begin_stage / finish
  bool line_open_ = false;  // a TTY line without its newline yet
};

}  // namespace demctl
