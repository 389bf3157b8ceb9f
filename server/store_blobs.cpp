// The store's blobs: a running job's checkpoint (one, replaced; dropped when the job ends), the
// prepared sample of a preparation job (shared once it succeeds) and a triaxial job's VTK snapshots
// (kept like samples). Uploads are taken from the current lease holder only and renew its lease.
#include <cmath>

#include "store_impl.hpp"
#include "store_rows.hpp"

namespace dem::server {

void Store::Impl::require_upload_size(const std::string& what, const std::string& data) const {
  const std::int64_t max = options.max_checkpoint_bytes;
  if (data.empty() || static_cast<std::int64_t>(data.size()) > max)
    throw RequestError(Code::InvalidArgument, what + " size = " + std::to_string(data.size()) + " bytes: allowed 1.." +
                                                  std::to_string(max) + " (--max-checkpoint-bytes)");
}

bool Store::Impl::has_prepared_sample(std::int64_t id) {
  Query q(db, "SELECT 1 FROM prepared_samples WHERE job_id = ?1");
  q.i64(1, id);
  return q.step();
}

void Store::Impl::drop_checkpoint(std::int64_t id) {
  Query d(db, "DELETE FROM checkpoints WHERE job_id = ?1");
  d.i64(1, id).run();
}

void Store::Impl::drop_prepared_sample(std::int64_t id) {
  Query d(db, "DELETE FROM prepared_samples WHERE job_id = ?1");
  d.i64(1, id).run();
}

std::int64_t Store::put_checkpoint(std::int64_t id, const std::string& lease_id, const v1::Checkpoint& meta_in,
                                   const std::string& data, std::int64_t now) {
  if (meta_in.samples() < 0 || meta_in.step() < 0)
    throw RequestError(Code::InvalidArgument, "checkpoint.samples = " + std::to_string(meta_in.samples()) +
                                                  ", checkpoint.step = " + std::to_string(meta_in.step()) +
                                                  ": allowed >= 0");
  impl_->require_upload_size("checkpoint", data);
  return impl_->write([&](Impl::Effects& fx) {
    const Impl::LeaseRow row = impl_->current_lease(id, lease_id);
    // A checkpoint counting samples the server has not stored would make a resumed job skip them.
    if (meta_in.samples() > row.max_seq)
      throw RequestError(Code::FailedPrecondition, "checkpoint of job " + std::to_string(id) + " counts " +
                                                       std::to_string(meta_in.samples()) + " samples but " +
                                                       std::to_string(row.max_seq) +
                                                       " are stored: report the samples first");
    v1::Checkpoint meta = meta_in;
    meta.set_size_bytes(static_cast<std::int64_t>(data.size()));
    meta.set_time_ms(now);
    {
      Query q(impl_->db, "SELECT attempt FROM jobs WHERE id = ?1");
      q.i64(1, id);
      if (q.step()) meta.set_attempt(static_cast<std::int32_t>(q.col_i64(0)));
    }
    {
      Query q(impl_->db, "INSERT OR REPLACE INTO checkpoints (job_id, meta, data) VALUES (?1, ?2, ?3)");
      q.i64(1, id).blob(2, serialize(meta)).blob(3, data).run();
    }
    const std::int64_t deadline = impl_->renew_lease(id, now);
    fx.touched(id);
    return deadline;
  });
}

std::optional<StoredCheckpoint> Store::checkpoint(std::int64_t id, const std::string& lease_id) {
  std::lock_guard lock(impl_->mu);
  impl_->current_lease(id, lease_id);  // the current lease holder only
  Query q(impl_->db, "SELECT meta, data FROM checkpoints WHERE job_id = ?1");
  q.i64(1, id);
  if (!q.step()) return std::nullopt;
  StoredCheckpoint c;
  c.meta = parse<v1::Checkpoint>(q.col_blob(0), "checkpoint", id);
  c.data = q.col_blob(1);
  if (static_cast<std::int64_t>(c.data.size()) != c.meta.size_bytes())
    throw StoreError("checkpoint of job " + std::to_string(id) + " has " + std::to_string(c.data.size()) +
                     " bytes, its record says " + std::to_string(c.meta.size_bytes()));
  return c;
}

std::int64_t Store::put_prepared_sample(std::int64_t id, const std::string& lease_id, const std::string& data,
                                       std::int64_t now) {
  impl_->require_upload_size("prepared sample", data);  // a prepared sample is a checkpoint's Simulation
  return impl_->write([&](Impl::Effects& fx) {
    const Impl::LeaseRow row = impl_->current_lease(id, lease_id);
    if (row.kind != v1::JOB_KIND_PREPARATION)
      throw RequestError(Code::InvalidArgument, "prepared sample for " + job_label(id, row.kind) +
                                                    ": allowed only for a preparation job");
    {
      Query q(impl_->db,
              "INSERT OR REPLACE INTO prepared_samples (job_id, key, data, create_time_ms) VALUES (?1, ?2, ?3, ?4)");
      q.i64(1, id).text(2, impl_->spec_key(id)).blob(3, data).i64(4, now).run();
    }
    const std::int64_t deadline = impl_->renew_lease(id, now);
    fx.touched(id);
    return deadline;
  });
}

std::string Store::prepared_sample(std::int64_t id, const std::string& lease_id) {
  std::lock_guard lock(impl_->mu);
  impl_->current_lease(id, lease_id);  // the current lease holder only
  const std::int64_t p = impl_->spec_of(id).prepared_sample_job();
  if (p == 0) throw RequestError(Code::NotFound, "job " + std::to_string(id) + " has no prepared sample");
  Query q(impl_->db, "SELECT data FROM prepared_samples WHERE job_id = ?1");
  q.i64(1, p);
  if (!q.step())
    throw RequestError(Code::NotFound, "prepared sample of preparation job " + std::to_string(p) + " (for job " +
                                           std::to_string(id) + ") not found");
  return q.col_blob(0);
}

bool Store::put_snapshot(const std::string& lease_id, const v1::Snapshot& s, std::int64_t now) {
  const std::int64_t id = s.job_id();
  if (!std::isfinite(s.eps1()) || !std::isfinite(s.time_s()) || s.step() < 0)
    throw RequestError(Code::InvalidArgument, "snapshot.eps1 = " + std::to_string(s.eps1()) + ", snapshot.time_s = " +
                                                  std::to_string(s.time_s()) + ", snapshot.step = " +
                                                  std::to_string(s.step()) + ": allowed finite, step >= 0");
  if (s.particles_vtp().empty() || s.walls_vtp().empty())
    throw RequestError(Code::InvalidArgument, "snapshot.particles_vtp and snapshot.walls_vtp: allowed non-empty");
  return impl_->write([&](Impl::Effects& fx) {
    const Impl::LeaseRow row = impl_->current_lease(id, lease_id);
    const v1::JobSpec spec = impl_->spec_of(id);
    // The index and strain must be the spec's: GetSnapshots and the .pvd rely on it.
    const auto& strains = spec.triaxial().snapshot_strains();
    if (strains.empty())
      throw RequestError(Code::InvalidArgument, "snapshot.index = " + std::to_string(s.index()) + ": job " +
                                                    std::to_string(id) + " asks for no snapshots");
    if (s.index() < 0 || s.index() >= strains.size())
      throw RequestError(Code::InvalidArgument, "snapshot.index = " + std::to_string(s.index()) + ": allowed 0.." +
                                                    std::to_string(strains.size() - 1) + " (job " +
                                                    std::to_string(id) + " asks for " +
                                                    std::to_string(strains.size()) + " snapshots)");
    if (s.eps1_target() != strains[s.index()])
      throw RequestError(Code::InvalidArgument, "snapshot.eps1_target = " + shown_number(s.eps1_target()) +
                                                    ": job " + std::to_string(id) + " asks for " +
                                                    shown_number(strains[s.index()]) + " at index " +
                                                    std::to_string(s.index()));
    bool stored = false;
    {
      Query q(impl_->db,
              "INSERT INTO snapshots (job_id, idx, eps1_target, eps1, step, time_s, particles, walls) "
              "VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8) ON CONFLICT (job_id, idx) DO NOTHING");
      q.i64(1, id).i64(2, s.index()).f64(3, s.eps1_target()).f64(4, s.eps1()).i64(5, s.step()).f64(6, s.time_s());
      q.blob(7, s.particles_vtp()).blob(8, s.walls_vtp()).run();
      stored = q.changes() > 0;
    }
    impl_->renew_lease(id, now);
    if (stored) fx.log.push_back(job_label(id, row.kind) + ": snapshot " + std::to_string(s.index()) + " stored");
    return stored;
  });
}

std::vector<int> Store::snapshot_indexes(std::int64_t id) {
  std::lock_guard lock(impl_->mu);
  if (!impl_->find(id)) throw not_found(id);
  Query q(impl_->db, "SELECT idx FROM snapshots WHERE job_id = ?1 ORDER BY idx");
  q.i64(1, id);
  std::vector<int> out;
  while (q.step()) out.push_back(static_cast<int>(q.col_i64(0)));
  return out;
}

std::optional<v1::Snapshot> Store::snapshot(std::int64_t id, int index) {
  std::lock_guard lock(impl_->mu);
  Query q(impl_->db,
          "SELECT eps1_target, eps1, step, time_s, particles, walls FROM snapshots WHERE job_id = ?1 AND idx = ?2");
  q.i64(1, id).i64(2, index);
  if (!q.step()) return std::nullopt;
  v1::Snapshot s;
  s.set_job_id(id);
  s.set_index(index);
  s.set_eps1_target(q.col_f64(0));
  s.set_eps1(q.col_f64(1));
  s.set_step(q.col_i64(2));
  s.set_time_s(q.col_f64(3));
  s.set_particles_vtp(q.col_blob(4));
  s.set_walls_vtp(q.col_blob(5));
  return s;
}

}  // namespace dem::server
