#include "report_stream.hpp"

#include <algorithm>

#include "backoff.hpp"
#include "channel.hpp"
#include "log.hpp"

namespace dem::worker {

namespace {
std::int64_t steady_ns() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(std::chrono::steady_clock::now().time_since_epoch())
      .count();
}
}  // namespace

ReportStream::ReportStream(v1::WorkerService::StubInterface& stub, std::string lease_id, std::int64_t job_id,
                           ReportSettings settings, long acked_seq)
    : stub_(stub),
      lease_id_(std::move(lease_id)),
      job_id_(job_id),
      settings_(settings),
      ctx_(std::make_unique<grpc::ClientContext>()),
      acked_seq_(acked_seq) {}

ReportStream::~ReportStream() {
  if (started_ && !closed_) close(true);
}

void ReportStream::arm(std::chrono::milliseconds timeout) {
  armed_until_ns_.store(steady_ns() + std::chrono::duration_cast<std::chrono::nanoseconds>(timeout).count());
}

void ReportStream::disarm() { armed_until_ns_.store(0); }

void ReportStream::mark_lost() { lost_.store(true, std::memory_order_release); }

void ReportStream::start() {
  if (started_) return;
  started_ = true;
  watchdog_ = std::thread([this] { watchdog_loop(); });
  arm(settings_.reply_timeout);
  stream_ = stub_.Report(ctx_.get());
  disarm();
  sender_ = std::thread([this] { sender_loop(); });
}

void ReportStream::push_sample(v1::Sample sample) {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    if (stopping_) return;
    pending_.push_back(std::move(sample));
  }
  cv_.notify_all();
}

void ReportStream::set_progress(v1::Progress progress) {
  bool urgent = false;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    if (progress.stage() != last_stage_ || progress.phase() != last_phase_) {
      last_stage_ = progress.stage();
      last_phase_ = progress.phase();
      progress_urgent_ = urgent = true;
    }
    progress_ = std::move(progress);
  }
  if (urgent) cv_.notify_all();
}

void ReportStream::sender_loop() {
  auto next = std::chrono::steady_clock::now();  // the first request, a heartbeat, at once
  auto earliest = next;
  for (;;) {
    v1::ReportRequest req;
    {
      std::unique_lock<std::mutex> lock(mutex_);
      // Samples arriving fast are batched: no two requests closer than min_interval (but a flush or
      // a close goes at once), and none further apart than the heartbeat.
      cv_.wait_until(lock, earliest, [this] { return stopping_ || finishing_; });
      cv_.wait_until(lock, next, [this] { return stopping_ || finishing_ || !pending_.empty() || progress_urgent_; });
      if (stopping_) break;
      if (finishing_ && pending_.empty() && !progress_) {
        flushed_ = true;
        break;
      }
      req.set_lease_id(lease_id_);
      req.set_job_id(job_id_);
      const std::size_t n = std::min(pending_.size(), settings_.max_batch);
      req.mutable_samples()->Reserve(static_cast<int>(n));
      for (std::size_t i = 0; i < n; ++i) *req.add_samples() = std::move(pending_[i]);
      pending_.erase(pending_.begin(), pending_.begin() + static_cast<std::ptrdiff_t>(n));
      if (progress_) {
        *req.mutable_progress() = std::move(*progress_);
        progress_.reset();
      }
      progress_urgent_ = false;
    }
    arm(settings_.reply_timeout);
    v1::ReportResponse resp;
    bool ok = stream_->Write(req) && stream_->Read(&resp);
    disarm();
    if (!ok) ok = resend_on_new_stream(req, resp);
    if (!ok) {
      mark_lost();
      break;
    }
    acked_.fetch_add(req.samples_size());
    if (req.samples_size() > 0)
      acked_seq_.store(std::max<long>(acked_seq_.load(), static_cast<long>(req.samples().rbegin()->seq())));
    deadline_ms_.store(resp.deadline_ms());
    if (resp.cancel()) cancel_.store(true, std::memory_order_release);
    const auto now = std::chrono::steady_clock::now();
    earliest = now + settings_.min_interval;
    next = now + settings_.heartbeat;
  }
}

bool ReportStream::resend_on_new_stream(const v1::ReportRequest& req, v1::ReportResponse& resp) {
  const auto give_up = std::chrono::steady_clock::now() + settings_.reply_timeout;
  Backoff backoff;
  for (;;) {
    if (lease_lost()) return false;  // the watchdog gave up on a hanging call
    // Why the old stream ended: a refusal of the lease is final, anything else (the server gone,
    // a restart, a broken connection) is worth another stream. The failed Write/Read means the
    // call is over, so Finish returns the server's status (not cancelled first: that would hide
    // it); the watchdog cancels a Finish that hangs.
    arm(settings_.close_timeout);
    const grpc::Status status = stream_->Finish();
    stream_finished_ = true;
    disarm();
    const grpc::StatusCode code = status.error_code();
    if (code == grpc::StatusCode::FAILED_PRECONDITION || code == grpc::StatusCode::NOT_FOUND ||
        code == grpc::StatusCode::INVALID_ARGUMENT || code == grpc::StatusCode::PERMISSION_DENIED ||
        code == grpc::StatusCode::UNAUTHENTICATED) {
      log_line("job " + std::to_string(job_id_) + ": report refused: " + status.error_message());
      return false;
    }
    {
      std::unique_lock<std::mutex> lock(mutex_);
      const auto wake = std::min(give_up, std::chrono::steady_clock::now() + backoff.next());
      cv_.wait_until(lock, wake, [this] { return stopping_; });
      if (stopping_ || std::chrono::steady_clock::now() >= give_up) return false;
      ctx_ = std::make_unique<grpc::ClientContext>();
      wire::wait_for_server(*ctx_);  // bounded by the watchdog (reply_timeout)
    }
    reconnects_.fetch_add(1);
    arm(settings_.reply_timeout);
    stream_ = stub_.Report(ctx_.get());
    stream_finished_ = false;
    const bool ok = stream_->Write(req) && stream_->Read(&resp);
    disarm();
    if (ok) {
      log_line("job " + std::to_string(job_id_) + ": report stream open again");
      return true;
    }
  }
}

void ReportStream::watchdog_loop() {
  std::unique_lock<std::mutex> lock(mutex_);
  while (!threads_done_) {
    watchdog_cv_.wait_for(lock, std::chrono::milliseconds(100));
    const std::int64_t until = armed_until_ns_.load();
    if (until != 0 && steady_ns() > until) {
      // A write, a read or the close hangs: the server or the network is gone. Whatever the server
      // thinks, this lease cannot be relied on any more.
      mark_lost();
      armed_until_ns_.store(0);
      ctx_->TryCancel();
    }
  }
}

void ReportStream::join_threads() {
  if (sender_.joinable()) sender_.join();
}

void ReportStream::finish_stream(bool cancel) {
  if (!stream_finished_) {  // a reconnect that gave up has finished it already
    if (cancel || lease_lost()) {
      ctx_->TryCancel();
    } else {
      // Half-close, then read to the end (the server sends nothing more) before Finish.
      arm(settings_.close_timeout);
      if (stream_->WritesDone()) {
        v1::ReportResponse extra;
        while (stream_->Read(&extra)) {
        }
      }
    }
    arm(settings_.close_timeout);
    const grpc::Status status = stream_->Finish();
    stream_finished_ = true;
    disarm();
    (void)status;  // what counts is which requests were acknowledged
  }
  {
    std::lock_guard<std::mutex> lock(mutex_);
    threads_done_ = true;
  }
  watchdog_cv_.notify_all();
  if (watchdog_.joinable()) watchdog_.join();
  closed_ = true;
}

bool ReportStream::flush_and_close() {
  if (!started_ || closed_) return false;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    finishing_ = true;
  }
  cv_.notify_all();
  join_threads();
  bool flushed = false;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    flushed = flushed_;
  }
  flushed = flushed && !lease_lost();
  finish_stream(!flushed);
  return flushed;
}

void ReportStream::close(bool hard) {
  if (!started_ || closed_) return;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    stopping_ = true;
    pending_.clear();
  }
  cv_.notify_all();
  if (hard) {
    std::lock_guard<std::mutex> lock(mutex_);
    ctx_->TryCancel();
  }
  join_threads();
  finish_stream(hard);
}

}  // namespace dem::worker
