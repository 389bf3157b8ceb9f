#include "report_stream.hpp"

#include <algorithm>

namespace dem::worker {

namespace {
std::int64_t steady_ns() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(std::chrono::steady_clock::now().time_since_epoch())
      .count();
}
}  // namespace

ReportStream::ReportStream(v1::WorkerService::StubInterface& stub, std::string lease_id, std::int64_t job_id,
                           ReportSettings settings)
    : stub_(stub), lease_id_(std::move(lease_id)), job_id_(job_id), settings_(settings) {}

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
  stream_ = stub_.Report(&ctx_);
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
  std::lock_guard<std::mutex> lock(mutex_);
  progress_ = std::move(progress);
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
      cv_.wait_until(lock, next, [this] { return stopping_ || finishing_ || !pending_.empty(); });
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
    }
    arm(settings_.reply_timeout);
    v1::ReportResponse resp;
    const bool ok = stream_->Write(req) && stream_->Read(&resp);
    disarm();
    if (!ok) {
      mark_lost();
      break;
    }
    acked_.fetch_add(req.samples_size());
    deadline_ms_.store(resp.deadline_ms());
    if (resp.cancel()) cancel_.store(true, std::memory_order_release);
    const auto now = std::chrono::steady_clock::now();
    earliest = now + settings_.min_interval;
    next = now + settings_.heartbeat;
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
      ctx_.TryCancel();
    }
  }
}

void ReportStream::join_threads() {
  if (sender_.joinable()) sender_.join();
}

void ReportStream::finish_stream(bool cancel) {
  if (cancel || lease_lost()) {
    ctx_.TryCancel();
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
  disarm();
  (void)status;  // what counts is which requests were acknowledged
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
  if (hard) ctx_.TryCancel();
  join_threads();
  finish_stream(hard);
}

}  // namespace dem::worker
