#include "store_rows.hpp"

namespace dem::server {

std::string serialize(const google::protobuf::Message& m) {
  std::string out;
  if (!m.SerializeToString(&out)) throw StoreError(std::string("cannot serialize ") + m.GetTypeName());
  return out;
}

v1::Job job_from_row(const Query& q) {
  v1::Job job;
  const std::int64_t id = q.col_i64(0);
  job.set_id(id);
  job.set_name("jobs/" + std::to_string(id));
  *job.mutable_spec() = parse<v1::JobSpec>(q.col_blob(3), "spec", id);
  job.set_state(static_cast<v1::JobState>(q.col_i64(2)));
  job.set_sweep(q.col_text(4));
  job.set_depends_on(q.col_i64(5));
  job.set_attempt(static_cast<std::int32_t>(q.col_i64(6)));
  job.set_worker(q.col_text(7));
  job.set_create_time_ms(q.col_i64(8));
  job.set_start_time_ms(q.col_i64(9));
  job.set_end_time_ms(q.col_i64(10));
  job.set_error(q.col_text(11));
  if (!q.col_null(12)) *job.mutable_progress() = parse<v1::Progress>(q.col_blob(12), "progress", id);
  job.set_cancel_requested(q.col_i64(13) != 0);
  if (!q.col_null(14)) {
    const auto r = parse<v1::CompleteRequest>(q.col_blob(14), "result", id);
    if (r.has_macro()) *job.mutable_macro() = r.macro();
    job.set_porosity(r.porosity());
    job.set_rd_reached(r.rd_reached());
    job.set_rd_prepared(r.rd_prepared());
    job.set_rd_at_sigma3(r.rd_at_sigma3());
    *job.mutable_rd_attempts() = r.rd_attempts();
    if (r.has_bounds()) *job.mutable_bounds() = r.bounds();
    *job.mutable_warnings() = r.warnings();
  }
  if (!job.has_bounds() && job.spec().has_bounds()) *job.mutable_bounds() = job.spec().bounds();
  job.set_sample_count(q.col_i64(15));
  job.set_owner(q.col_text(16));
  if (!q.col_null(17)) *job.mutable_checkpoint() = parse<v1::Checkpoint>(q.col_blob(17), "checkpoint", id);
  return job;
}

CampaignRecord campaign_from_row(const Query& q) {
  CampaignRecord r;
  r.id = q.col_i64(0);
  r.spec = parse<v1::CampaignSpec>(q.col_blob(1), "campaign spec", r.id);
  r.state = static_cast<v1::CampaignState>(q.col_i64(2));
  r.message = q.col_text(3);
  r.owner = q.col_text(4);
  r.create_time_ms = q.col_i64(5);
  r.end_time_ms = q.col_i64(6);
  r.rounds = static_cast<int>(q.col_i64(7));
  return r;
}

}  // namespace dem::server
