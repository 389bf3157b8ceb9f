#pragma once
// The Report stream of one leased job (WorkerService.Report, bidi): a sender thread batches the
// pending samples and the latest progress and sends them at least every `heartbeat` (an empty
// request is the heartbeat), reads the one reply per request, and raises the cancel flag when a
// reply says cancel. A failed write or read, the stream's end, or a reply overdue by more than
// `reply_timeout` raises the lease-lost flag (the server re-queues the job when the lease expires).
//
// The job's thread feeds the Outbox (push_sample / set_progress) and checks the flags from its event
// handlers; when the job is done it calls flush_and_close, which returns only when the server has
// acknowledged every sample (so they are stored before Complete).
#include <grpcpp/grpcpp.h>

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "dem/v1/dem.grpc.pb.h"

namespace dem::worker {

struct ReportSettings {
  std::chrono::milliseconds heartbeat{1000};        ///< at most this long between requests
  std::chrono::milliseconds min_interval{100};      ///< at least this long between requests (batching)
  std::size_t max_batch = 500;                      ///< samples per request
  std::chrono::milliseconds reply_timeout{30000};   ///< a reply (or a write) taking longer: lease lost
  std::chrono::milliseconds close_timeout{5000};    ///< WritesDone + Finish taking longer: cancelled
};

class ReportStream {
 public:
  /// `acked_seq`: the samples the server already holds (a job resumed from a checkpoint).
  ReportStream(v1::WorkerService::StubInterface& stub, std::string lease_id, std::int64_t job_id,
               ReportSettings settings = {}, long acked_seq = 0);
  ~ReportStream();  ///< closes hard if still open
  ReportStream(const ReportStream&) = delete;
  ReportStream& operator=(const ReportStream&) = delete;

  /// Opens the stream and starts the sender (its first request, a heartbeat, goes at once).
  void start();

  // --- the job's side (any thread) ---
  void push_sample(v1::Sample sample);
  /// Replaces the progress to send with the next request. The first progress of a new stage or
  /// phase goes at once (min_interval apart), not at the next heartbeat: a stage shorter than the
  /// heartbeat would otherwise never be seen by the server, the dashboard or `demctl watch`.
  void set_progress(v1::Progress progress);
  /// A reply said cancel.
  bool cancel_requested() const noexcept { return cancel_.load(std::memory_order_acquire); }
  /// The stream broke or ended, or a reply was overdue.
  bool lease_lost() const noexcept { return lost_.load(std::memory_order_acquire); }
  /// Last lease deadline from the server [Unix ms] (0 before the first reply).
  std::int64_t deadline_ms() const noexcept { return deadline_ms_.load(); }
  /// Samples acknowledged by the server so far.
  long samples_acked() const noexcept { return acked_.load(); }
  /// The highest sample seq the server has acknowledged (or held from the start).
  long acked_seq() const noexcept { return acked_seq_.load(); }
  /// Times the stream was opened again after breaking.
  long reconnects() const noexcept { return reconnects_.load(); }

  /// Sends every pending sample (batches of max_batch), waits for every reply, then WritesDone and
  /// Finish. True when the server acknowledged them all (the stream's final status does not matter then).
  bool flush_and_close();
  /// Stops after the exchange in flight; drops pending samples. hard: cancels the call at once
  /// (lease lost, worker stopping); otherwise WritesDone + Finish (job failed or cancelled).
  void close(bool hard);

 private:
  void sender_loop();
  void watchdog_loop();
  void arm(std::chrono::milliseconds timeout);  ///< the blocking call starting now must end within timeout
  void disarm();
  void mark_lost();
  void join_threads();
  void finish_stream(bool cancel);
  /// After a failed exchange: a new stream with the same lease and `req` sent again, until it is
  /// answered (true), the server refuses the lease, the reply timeout passes or close is requested.
  bool resend_on_new_stream(const v1::ReportRequest& req, v1::ReportResponse& resp);

  v1::WorkerService::StubInterface& stub_;
  const std::string lease_id_;
  const std::int64_t job_id_;
  const ReportSettings settings_;

  // Replaced on a reconnect (under mutex_, since the watchdog and close() cancel it).
  std::unique_ptr<grpc::ClientContext> ctx_;
  std::unique_ptr<grpc::ClientReaderWriterInterface<v1::ReportRequest, v1::ReportResponse>> stream_;
  bool stream_finished_ = false;  // Finish() was called on stream_ (it may be called once)

  std::mutex mutex_;
  std::condition_variable cv_;           // sender: work to do or closing
  std::condition_variable watchdog_cv_;  // watchdog: closing
  std::vector<v1::Sample> pending_;  // guarded by mutex_
  std::optional<v1::Progress> progress_;
  bool progress_urgent_ = false;      // progress_ opens a new stage or phase
  std::string last_stage_, last_phase_;  // of the last progress set
  bool finishing_ = false;  // flush requested
  bool stopping_ = false;   // close requested
  bool flushed_ = false;    // every sample acknowledged after finishing_
  bool threads_done_ = false;

  std::atomic<bool> cancel_{false};
  std::atomic<bool> lost_{false};
  std::atomic<std::int64_t> deadline_ms_{0};
  std::atomic<long> acked_{0};
  std::atomic<long> acked_seq_{0};
  std::atomic<long> reconnects_{0};
  std::atomic<std::int64_t> armed_until_ns_{0};  // steady clock; 0: nothing in flight

  bool started_ = false;
  bool closed_ = false;
  std::thread sender_;
  std::thread watchdog_;
};

}  // namespace dem::worker
