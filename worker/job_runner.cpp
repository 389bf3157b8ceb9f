#include "job_runner.hpp"

#include <chrono>
#include <cstdio>

#include "backoff.hpp"
#include "channel.hpp"
#include "checkpoint_uploader.hpp"
#include "convert.hpp"
#include "dem/job_report.hpp"
#include "log.hpp"

namespace dem::worker {

WireEvents::WireEvents(std::function<void(v1::Sample)> on_sample, std::function<void(v1::Progress)> on_progress,
                       std::function<void()> check, long first_seq)
    : on_sample_(std::move(on_sample)),
      on_progress_(std::move(on_progress)),
      check_(std::move(check)),
      seq_(first_seq) {}

JobEvents WireEvents::events() {
  JobEvents e;
  e.on_stage = [this](const std::string& stage) {
    check_();
    stage_ = stage;
    v1::Progress p;
    p.set_stage(stage_);
    on_progress_(std::move(p));
  };
  e.on_progress = [this](const Progress& p) {
    check_();
    on_progress_(wire::to_proto(p, stage_));
  };
  e.on_sample = [this](const TriaxialSample& s) {
    check_();
    on_sample_(wire::to_proto(s, ++seq_));
  };
  e.on_shear = [this](const TriaxialSample& now, double fraction) {
    check_();
    on_progress_(wire::shear_progress(now, fraction, stage_));
  };
  return e;
}

std::string worker_result_json(const JobSpec& spec, const JobOutcome& outcome, std::int64_t job_id) {
  const RunRecord record{"dem-worker", "job " + std::to_string(job_id), {}};
  return job_result_json(spec, outcome, record).dump(2) + "\n";
}

v1::CompleteRequest make_complete_request(const std::string& lease_id, std::int64_t job_id, const JobSpec& spec,
                                          const JobOutcome& outcome) {
  v1::CompleteRequest req;
  req.set_lease_id(lease_id);
  req.set_job_id(job_id);
  req.set_result_json(worker_result_json(spec, outcome, job_id));
  if (outcome.bounds_known) *req.mutable_bounds() = wire::to_proto(outcome.bounds);
  if (outcome.triaxial) {
    const auto& samples = outcome.triaxial->samples;
    const double rotation = samples.empty() ? 0.0 : samples.back().rotation;
    const double path = samples.empty() ? 0.0 : samples.back().rotation_path;
    *req.mutable_macro() = wire::to_proto(outcome.triaxial->macro, rotation, path);
  }
  req.set_porosity(outcome.porosity());
  if (const std::optional<double> rd = outcome.rd()) req.set_rd_reached(*rd);
  if (const std::optional<double> rd = outcome.rd_prepared()) req.set_rd_prepared(*rd);
  if (const std::optional<double> rd = outcome.rd_at_sigma3()) req.set_rd_at_sigma3(*rd);
  for (const dem::RdAttempt& a : outcome.rd_attempts) *req.add_rd_attempts() = wire::to_proto(a);
  for (const std::string& w : outcome.warnings()) req.add_warnings(w);
  return req;
}

const char* job_end_name(JobEnd end) {
  switch (end) {
    case JobEnd::Succeeded: return "succeeded";
    case JobEnd::Failed: return "failed";
    case JobEnd::Cancelled: return "cancelled";
    case JobEnd::Dropped: return "dropped";
  }
  return "?";
}

JobRunner::JobRunner(v1::WorkerService::StubInterface& stub, int threads, StopSource& stop, RunnerSettings settings)
    : stub_(stub), threads_(threads), stop_(stop), settings_(settings) {}

namespace {

bool retryable(grpc::StatusCode code) {
  return code == grpc::StatusCode::UNAVAILABLE || code == grpc::StatusCode::DEADLINE_EXCEEDED;
}

}  // namespace

grpc::Status JobRunner::call_with_retry(const std::string& what,
                                        const std::function<grpc::Status(grpc::ClientContext&)>& call) {
  Backoff backoff;
  for (bool retry = false;; retry = true) {
    grpc::ClientContext ctx;
    ctx.set_deadline(std::chrono::system_clock::now() + settings_.rpc_timeout);
    if (retry) wire::wait_for_server(ctx);
    const grpc::Status status = call(ctx);
    if (status.ok() || !retryable(status.error_code()) || stop_.stop_requested()) return status;
    const auto delay = backoff.next();
    log_line(what + ": " + status_text(status) + "; retrying in " + std::to_string(delay.count()) + " ms");
    if (!stop_.sleep_for(delay)) return status;
  }
}

JobReport JobRunner::fail(const std::string& lease_id, std::int64_t job_id, const std::string& error, bool cancelled,
                          long samples) {
  v1::FailRequest req;
  req.set_lease_id(lease_id);
  req.set_job_id(job_id);
  req.set_error(error);
  req.set_cancelled(cancelled);
  const grpc::Status status = call_with_retry("job " + std::to_string(job_id) + ": Fail", [&](grpc::ClientContext& ctx) {
    v1::FailResponse resp;
    return stub_.Fail(&ctx, req, &resp);
  });
  JobReport r;
  r.samples = samples;
  if (status.ok()) {
    r.end = cancelled ? JobEnd::Cancelled : JobEnd::Failed;
    r.detail = error;
  } else {
    r.end = JobEnd::Dropped;
    r.detail = std::string(cancelled ? "cancelled" : "failed (" + error + ")") + " but Fail was refused: " +
               status_text(status);
  }
  return r;
}

grpc::Status JobRunner::fetch_chunks(
    const std::string& what,
    const std::function<std::unique_ptr<grpc::ClientReaderInterface<v1::CheckpointChunk>>(grpc::ClientContext&)>& open,
    std::string& blob) {
  return call_with_retry(what, [&](grpc::ClientContext& ctx) {
    blob.clear();
    auto reader = open(ctx);
    v1::CheckpointChunk chunk;
    while (reader->Read(&chunk)) {
      if (chunk.offset() != static_cast<std::int64_t>(blob.size()))
        return grpc::Status(grpc::StatusCode::DATA_LOSS, what + ": chunk out of order");
      blob += chunk.data();
    }
    return reader->Finish();
  });
}

std::string JobRunner::fetch_checkpoint(const v1::LeaseResponse& lease) {
  const v1::Job& job = lease.job();
  if (!job.has_checkpoint()) return {};
  const std::string tag = "job " + std::to_string(job.id());
  std::string blob;
  v1::GetCheckpointRequest req;
  req.set_lease_id(lease.lease_id());
  req.set_job_id(job.id());
  const grpc::Status status =
      fetch_chunks(tag + ": GetCheckpoint", [&](grpc::ClientContext& ctx) { return stub_.GetCheckpoint(&ctx, req); }, blob);
  if (!status.ok()) {
    log_line(tag + ": checkpoint not fetched (" + status_text(status) + "): starting over");
    return {};
  }
  if (static_cast<std::int64_t>(blob.size()) != job.checkpoint().size_bytes()) {
    log_line(tag + ": checkpoint has " + std::to_string(blob.size()) + " bytes, expected " +
             std::to_string(job.checkpoint().size_bytes()) + ": starting over");
    return {};
  }
  return blob;
}

grpc::Status JobRunner::release(const std::string& lease_id, std::int64_t job_id, const std::string& reason) {
  v1::ReleaseJobRequest req;
  req.set_lease_id(lease_id);
  req.set_job_id(job_id);
  req.set_reason(reason);
  grpc::ClientContext ctx;
  ctx.set_deadline(std::chrono::system_clock::now() + settings_.rpc_timeout);
  v1::ReleaseJobResponse resp;
  return stub_.ReleaseJob(&ctx, req, &resp);
}

JobReport JobRunner::run(const v1::LeaseResponse& lease) {
  const auto t0 = std::chrono::steady_clock::now();
  const v1::Job& job = lease.job();
  const std::int64_t id = job.id();
  const std::string& lease_id = lease.lease_id();
  const std::string tag = "job " + std::to_string(id);
  std::string kind = v1::JobKind_Name(job.spec().kind());
  try {
    kind = job_kind_name(wire::from_proto(job.spec().kind()));
  } catch (const std::exception&) {
    // an unknown kind: Fail below says so
  }
  log_line(tag + " start: " + kind + ", attempt " + std::to_string(job.attempt()) +
           ", " + std::to_string(threads_) + " threads, lease " + lease_id);

  const auto finish = [&](JobReport r) {
    r.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    char secs[32];
    std::snprintf(secs, sizeof secs, "%.1f", r.seconds);
    std::string line = tag + " end: " + job_end_name(r.end) + " after " + secs + " s, " + std::to_string(r.samples) +
                       " samples";
    if (!r.detail.empty()) line += ": " + r.detail;
    log_line(line);
    return r;
  };

  JobSpec spec;
  try {
    spec = wire::from_proto(job.spec(), threads_);
  } catch (const std::exception& e) {
    return finish(fail(lease_id, id, e.what(), false, 0));
  }
  // A shared prepared sample is part of the spec (its fingerprint too): fetched before anything else.
  if (const std::int64_t p = job.spec().prepared_sample_job(); p != 0) {
    v1::GetPreparedSampleRequest req;
    req.set_lease_id(lease_id);
    req.set_job_id(id);
    const grpc::Status status = fetch_chunks(
        tag + ": GetPreparedSample", [&](grpc::ClientContext& ctx) { return stub_.GetPreparedSample(&ctx, req); },
        spec.prepared_sample);
    if (!status.ok()) {
      if (stop_.stop_requested()) return finish({JobEnd::Dropped, "worker stopping", 0, 0.0});
      return finish(fail(lease_id, id, "prepared sample of preparation job " + std::to_string(p) +
                                           " not fetched: " + status_text(status), false, 0));
    }
    log_line(tag + " starts from the prepared sample of job " + std::to_string(p) + " (" +
             std::to_string(spec.prepared_sample.size()) + " bytes)");
  }

  // Resume from the lease's checkpoint when it is one of this job and this format.
  std::string resume = fetch_checkpoint(lease);
  long first_seq = 0;
  if (!resume.empty()) {
    try {
      const CheckpointInfo info = read_checkpoint_info(resume);
      if (info.samples_emitted != job.checkpoint().samples())
        throw CheckpointError("it counts " + std::to_string(info.samples_emitted) + " samples, the server " +
                              std::to_string(job.checkpoint().samples()));
      first_seq = info.samples_emitted;
      log_line(tag + " resumes from its checkpoint: " + info.stage + ", step " + std::to_string(info.step) + ", " +
               std::to_string(first_seq) + " samples");
    } catch (const CheckpointError& e) {
      log_line(tag + ": checkpoint unusable (" + e.what() + "): starting over");
      resume.clear();
    }
  }

  const bool checkpoints = settings_.checkpoint_interval.count() > 0;
  ReportStream stream(stub_, lease_id, id, settings_.report, first_seq);
  stream.start();
  CheckpointUploader uploader(stub_, lease_id, id, [&stream] { return stream.acked_seq(); }, settings_.rpc_timeout);
  WireEvents wire_events([&stream](v1::Sample s) { stream.push_sample(std::move(s)); },
                         [&stream](v1::Progress p) { stream.set_progress(std::move(p)); },
                         [&] {
                           // With checkpoints a stop is taken at the next safe point (checkpoint_due).
                           if (!checkpoints && stop_.stop_requested()) throw WorkerStopping();
                           if (stream.lease_lost()) throw LeaseLost();
                           if (stream.cancel_requested()) throw JobCancelled("cancelled");
                         },
                         first_seq);
  JobEvents events = wire_events.events();
  using Clock = std::chrono::steady_clock;
  Clock::time_point next_checkpoint = Clock::now() + settings_.checkpoint_interval;
  bool final_checkpoint = false;
  if (checkpoints) {
    events.checkpoint_due = [&] { return stop_.stop_requested() || Clock::now() >= next_checkpoint; };
    events.on_checkpoint = [&](const CheckpointInfo& info, std::string blob) {
      uploader.offer(info, std::move(blob));
      next_checkpoint = Clock::now() + settings_.checkpoint_interval;
      if (stop_.stop_requested()) {
        final_checkpoint = true;
        throw WorkerStopping();
      }
    };
  }

  // Snapshots go up as they are taken, on the job's thread: they are rare (at most a few per
  // percent of strain) and each is one message. The network is retried like the other calls; a
  // refusal (a lease no longer current, a snapshot over the server's message size) is logged and
  // the job goes on: the report stream notices a lost lease.
  events.on_snapshot = [&](const TriaxialSnapshot& snap) {
    v1::PutSnapshotRequest req;
    req.set_lease_id(lease_id);
    *req.mutable_snapshot() = wire::to_proto(snap, id);
    const std::string what = tag + ": snapshot " + std::to_string(snap.index);
    const grpc::Status status = call_with_retry(what, [&](grpc::ClientContext& ctx) {
      v1::PutSnapshotResponse resp;
      return stub_.PutSnapshot(&ctx, req, &resp);
    });
    const std::size_t bytes = snap.particles_vtp.size() + snap.walls_vtp.size();
    if (status.ok()) {
      log_line(what + " at eps1 = " + std::to_string(snap.eps1) + " stored (" + std::to_string(bytes) + " bytes)");
    } else {
      log_line(what + " (" + std::to_string(bytes) + " bytes) not stored: " + status_text(status) +
               (status.error_code() == grpc::StatusCode::RESOURCE_EXHAUSTED
                    ? " (larger than the server's --max-message-bytes: raise it)"
                    : ""));
    }
  };

  JobOutcome outcome;
  try {
    try {
      outcome = run_job(spec, events, resume);
    } catch (const CheckpointError& e) {
      if (resume.empty()) throw;
      // It passed read_checkpoint_info but not the full check (e.g. of another spec): the same
      // samples come from a run from the start.
      log_line(tag + ": checkpoint refused (" + e.what() + "): starting over");
      resume.clear();
      wire_events.restart_at(0);
      outcome = run_job(spec, events, resume);
    }
  } catch (const WorkerStopping&) {
    // Hand the job back: the final checkpoint stored (after the samples it counts), then released.
    std::string detail = "worker stopping";
    if (final_checkpoint) {
      const bool stored = uploader.wait_stored(settings_.handback_timeout);
      detail += stored ? "; final checkpoint stored" : "; the final checkpoint was not stored";
    }
    if (!stream.flush_and_close()) stream.close(true);
    const grpc::Status released = release(lease_id, id, "worker " + std::string(final_checkpoint ? "stopped" : "stopping"));
    detail += released.ok() ? "; handed back to the server" : "; ReleaseJob failed (" + status_text(released) +
                                                                  "): the lease will expire and the job be re-queued";
    return finish({JobEnd::Dropped, detail, wire_events.samples(), 0.0});
  } catch (const LeaseLost&) {
    stream.close(true);
    return finish({JobEnd::Dropped, "lease lost (report stream broken or ended)", wire_events.samples(), 0.0});
  } catch (const JobCancelled& e) {
    const bool by_server = stream.cancel_requested();
    stream.close(false);
    return finish(fail(lease_id, id, by_server ? "cancelled" : e.what(), by_server, wire_events.samples()));
  } catch (const std::exception& e) {
    stream.close(false);
    return finish(fail(lease_id, id, e.what(), false, wire_events.samples()));
  }

  // Every sample stored before Complete.
  if (!stream.flush_and_close()) {
    return finish({JobEnd::Dropped, "lease lost while sending the last samples", wire_events.samples(), 0.0});
  }
  if (spec.kind == JobKind::Preparation) {
    // Stored before Complete, which the server refuses without it.
    const grpc::Status put = call_with_retry(tag + ": PutPreparedSample", [&](grpc::ClientContext& ctx) {
      v1::PutPreparedSampleResponse resp;
      auto writer = stub_.PutPreparedSample(&ctx, &resp);
      return upload_chunks(*writer, lease_id, id, {}, outcome.prepared_state);
    });
    if (!put.ok()) {
      if (put.error_code() == grpc::StatusCode::FAILED_PRECONDITION)  // the lease is no longer ours
        return finish({JobEnd::Dropped, "prepared sample refused: " + status_text(put), wire_events.samples(), 0.0});
      return finish(fail(lease_id, id, "prepared sample (" + std::to_string(outcome.prepared_state.size()) +
                                           " bytes) not stored: " + status_text(put), false, wire_events.samples()));
    }
  }
  v1::CompleteRequest req;
  try {
    req = make_complete_request(lease_id, id, spec, outcome);
  } catch (const std::exception& e) {
    return finish(fail(lease_id, id, std::string("result: ") + e.what(), false, wire_events.samples()));
  }
  const grpc::Status status = call_with_retry(tag + ": Complete", [&](grpc::ClientContext& ctx) {
    v1::CompleteResponse resp;
    return stub_.Complete(&ctx, req, &resp);
  });
  if (!status.ok()) {
    return finish({JobEnd::Dropped, "finished but Complete was refused: " + status_text(status), wire_events.samples(),
                   0.0});
  }
  return finish({JobEnd::Succeeded, "", wire_events.samples(), 0.0});
}

}  // namespace dem::worker
