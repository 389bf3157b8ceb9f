#pragma once
// Rows <-> protos: how the store's tables hold dem.v1 messages (serialized blobs and columns) and how
// a row is read back into the message the API answers.
#include <cstdint>
#include <string>

#include "sqlite_db.hpp"
#include "store.hpp"

namespace dem::server {

/// The columns job_from_row reads, in its order (a macro: it is pasted into SQL literals).
#define DEM_JOB_COLUMNS                                                                                        \
  "id, kind, state, spec, sweep, depends_on, attempt, worker, create_time_ms, start_time_ms, end_time_ms, "  \
  "error, progress, cancel_requested, result, "                                                              \
  "(SELECT coalesce(max(seq), 0) FROM samples WHERE samples.job_id = jobs.id), owner, "                      \
  "(SELECT meta FROM checkpoints WHERE checkpoints.job_id = jobs.id)"

/// The columns campaign_from_row reads, in its order.
#define DEM_CAMPAIGN_COLUMNS "id, spec, state, message, owner, create_time_ms, end_time_ms, rounds"

/// A stored message; StoreError ("corrupt <what> of job <id>") when the bytes are not one.
template <class Message>
Message parse(const std::string& bytes, const char* what, std::int64_t id) {
  Message m;
  if (!m.ParseFromString(bytes)) throw StoreError(std::string("corrupt ") + what + " of job " + std::to_string(id));
  return m;
}

std::string serialize(const google::protobuf::Message& m);

/// The job of a row of DEM_JOB_COLUMNS: its spec, state, result (macro, porosity, bounds, warnings),
/// sample count and checkpoint.
v1::Job job_from_row(const Query& q);

/// The campaign of a row of DEM_CAMPAIGN_COLUMNS, without its candidates.
CampaignRecord campaign_from_row(const Query& q);

}  // namespace dem::server
