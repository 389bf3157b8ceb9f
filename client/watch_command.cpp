#include "watch_command.hpp"

#include <algorithm>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <thread>

#include "channel.hpp"
#include "cli_support.hpp"
#include "convert.hpp"
#include "progress.hpp"
#include "service_command.hpp"

namespace demctl {

namespace {

using nlohmann::json;
using Clock = std::chrono::steady_clock;

bool terminal(dem::v1::JobState s) {
  return s == dem::v1::JOB_STATE_SUCCEEDED || s == dem::v1::JOB_STATE_FAILED || s == dem::v1::JOB_STATE_CANCELLED;
}

void emit(const json& j) {
  const std::string line = j.dump() + "\n";
  std::fwrite(line.data(), 1, line.size(), stdout);
  std::fflush(stdout);
}

json job_event(const dem::v1::Job& job) {
  return {{"event", "job"},          {"id", job.id()},
          {"state", dem::wire::state_name(job.state())},
          {"worker", job.worker()},  {"attempt", job.attempt()},
          {"sample_count", job.sample_count()},
          {"error", job.error()}};
}

json sample_event(const dem::v1::Sample& s) {
  return {{"event", "sample"},      {"seq", s.seq()},           {"step", s.step()},         {"time_s", s.time_s()},
          {"eps1", s.eps1()},       {"eps3", s.eps3()},         {"eps_v", s.eps_v()},       {"sigma1_pa", s.sigma1_pa()},
          {"sigma3_pa", s.sigma3_pa()}, {"q_pa", s.q_pa()},     {"p_pa", s.p_pa()},         {"porosity", s.porosity()},
          {"coordination", s.coordination()}, {"rotation_rad", s.rotation_rad()}, {"unbalanced", s.unbalanced()},
          {"rotation_path_rad", s.rotation_path_rad()}};
}

json progress_event(const dem::v1::Progress& p) {
  return {{"event", "progress"},     {"stage", p.stage()},       {"phase", p.phase()},
          {"porosity", p.porosity()}, {"mean_stress_pa", p.mean_stress_pa()},
          {"fraction", p.fraction()}, {"step", p.step()},
          {"eps1", p.eps1()},         {"q_pa", p.q_pa()},         {"eps_v", p.eps_v()},
          {"unbalanced", p.unbalanced_ratio()}, {"unbalanced_max", p.unbalanced_max()}};
}

/// The live line: its stage label says the job, its state and the stage of the protocol.
class LiveLine {
 public:
  explicit LiveLine(std::int64_t id) : id_(id), line_(ProgressLine::for_stderr()) {}
  void job(const dem::v1::Job& job) {
    state_ = dem::wire::state_name(job.state());
    final_strain_ = job.spec().triaxial().final_strain();
    relabel();
  }
  void progress(const dem::v1::Progress& p) {
    // A sample may come before the shear's first progress: "triaxial" and "3/3 triaxial" are one stage.
    if (p.stage() != stage_ && !(shear(stage_) && shear(p.stage()))) {
      stage_ = p.stage();
      relabel();
    }
    // Without a phase: only the start of a stage.
    if (p.phase().empty()) return;
    if (p.phase() == "shear") {
      line_.update_shear(dem::wire::shear_state(p), p.fraction());
      return;
    }
    line_.update(dem::wire::from_proto(p));
  }
  void sample(const dem::v1::Sample& s) {
    if (!shear(stage_)) {
      stage_ = "triaxial";
      relabel();
    }
    const double fraction = final_strain_ > 0.0 ? std::clamp(s.eps1() / final_strain_, 0.0, 1.0) : 0.0;
    line_.update_shear(dem::wire::from_proto(s), fraction);
  }
  void finish() { line_.finish(); }

 private:
  static bool shear(const std::string& stage) { return stage.find("triaxial") != std::string::npos; }
  void relabel() {
    const std::string label = "job " + std::to_string(id_) + " " + state_ + (stage_.empty() ? "" : ", " + stage_);
    if (label == label_) return;
    label_ = label;
    line_.finish();
    line_.begin_stage(label);
  }
  std::int64_t id_;
  ProgressLine line_;
  std::string state_, stage_, label_;
  double final_strain_ = 0.0;
};

}  // namespace

int watch_command(ServiceClient& client, const WatchOptions& o, std::FILE* summary) {
  std::int64_t last_seq = o.after_seq;
  std::optional<dem::v1::Job> last_job;
  LiveLine live(o.id);
  std::chrono::milliseconds backoff{200};
  // Since when the stream has been down (reset by any event).
  bool down = false;
  Clock::time_point down_since;
  for (;;) {
    grpc::ClientContext context;
    dem::v1::WatchJobRequest request;
    request.set_id(o.id);
    request.set_after_seq(last_seq);
    std::unique_ptr<grpc::ClientReader<dem::v1::WatchJobResponse>> reader = client.stub().WatchJob(&context, request);
    dem::v1::WatchJobResponse event;
    while (reader->Read(&event)) {
      down = false;
      backoff = std::chrono::milliseconds(200);
      switch (event.event_case()) {
        case dem::v1::WatchJobResponse::kJob:
          last_job = event.job();
          if (o.json) emit(job_event(event.job()));
          else live.job(event.job());
          break;
        case dem::v1::WatchJobResponse::kSample:
          if (event.sample().seq() <= last_seq) break;  // already shown (a replay after a reconnect)
          last_seq = event.sample().seq();
          if (o.json) emit(sample_event(event.sample()));
          else live.sample(event.sample());
          break;
        case dem::v1::WatchJobResponse::kProgress:
          if (o.json) emit(progress_event(event.progress()));
          else live.progress(event.progress());
          break;
        default: break;
      }
    }
    const grpc::Status status = reader->Finish();
    if (status.ok() && last_job && terminal(last_job->state())) break;
    const grpc::StatusCode code = status.error_code();
    if (code == grpc::StatusCode::NOT_FOUND || code == grpc::StatusCode::INVALID_ARGUMENT ||
        code == grpc::StatusCode::PERMISSION_DENIED || code == grpc::StatusCode::UNIMPLEMENTED) {
      live.finish();
      client.check(status);
    }
    // Dropped (server restart, network): re-attach after last_seq, with backoff, for a while.
    const std::string last_error = status.ok() ? "the stream ended before the job did" : status.error_message();
    if (!down) {
      down = true;
      down_since = Clock::now();
    }
    if (Clock::now() - down_since > kReconnectFor) {
      live.finish();
      throw ServiceError(kExitUnreachable,
                         client.unreachable("watch of job " + std::to_string(o.id) + " lost for " +
                                            std::to_string(kReconnectFor.count()) + " s: " + last_error));
    }
    std::this_thread::sleep_for(backoff);
    client.reconnect(backoff);
    backoff = std::min(backoff * 2, std::chrono::milliseconds(dem::wire::kMaxReconnectBackoffMs));
  }
  live.finish();
  const dem::v1::Job& job = *last_job;
  const std::string id = "job " + std::to_string(job.id());
  if (job.state() == dem::v1::JOB_STATE_SUCCEEDED) {
    if (!o.json) {
      std::fprintf(summary, "%s succeeded (%ld samples)\n", id.c_str(), static_cast<long>(job.sample_count()));
      std::fflush(summary);
    }
    return 0;
  }
  const bool cancelled = job.state() == dem::v1::JOB_STATE_CANCELLED;
  std::fprintf(stderr, "demctl: %s %s%s%s\n", id.c_str(), cancelled ? "was cancelled" : "failed",
               job.error().empty() ? "" : ": ", job.error().c_str());
  return kExitFailed;
}

namespace {

struct WatchFlags {
  explicit WatchFlags(CLI::App& app)
      : leaf(app, "watch", "follow a job until it ends: exit 0 succeeded, 1 failed or cancelled"),
        id(leaf.app(), "ID", "job id"),
        after_seq(leaf.app(), "--after-seq", "replay only samples after this seq", "N"),
        format(leaf.app(), {"text", "json"}) {
    leaf.app()->footer("--format json: one JSON object per line on stdout for each event (job, sample, progress).");
  }
  CLI::App* app() const { return leaf.app(); }

  Run check() const {
    leaf.reject_extras();
    WatchOptions o;
    o.id = parse_id(leaf, id, "job");
    if (after_seq.given())
      o.after_seq = parse_integer("--after-seq", after_seq.text, 0, "an integer >= 0 (a sample seq)");
    o.json = format.value() == "json";
    return leaf.run([o](ServiceClient& client) { return watch_command(client, o); });
  }

  ServiceLeaf leaf;
  TextOption id, after_seq;
  FormatFlag format;
};

}  // namespace

Command add_watch_command(CLI::App& app) { return make_command<WatchFlags>(app); }

}  // namespace demctl
