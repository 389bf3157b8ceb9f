// The store's reads: one job, pages of jobs, samples, results, sweeps and the counts by state. Each
// takes the lock, so that what it reads is one committed state.
#include "store_impl.hpp"
#include "store_rows.hpp"

namespace dem::server {

namespace {

/// Fills every named value of a proto enum but 0 (UNSPECIFIED) with the counts of `sql`
/// (SELECT state, count(*) ... GROUP BY state), 0 for states without rows.
template <class State, class IsValid>
std::map<State, std::int64_t> counts_by_state(Db& db, const char* sql, int max_state, IsValid is_valid) {
  std::map<State, std::int64_t> counts;
  for (int s = 1; s <= max_state; ++s)
    if (is_valid(s)) counts[static_cast<State>(s)] = 0;
  Query q(db, sql);
  while (q.step()) {
    const auto state = q.col_i64(0);
    if (is_valid(static_cast<int>(state)) && state != 0) counts[static_cast<State>(state)] = q.col_i64(1);
  }
  return counts;
}

}  // namespace

std::optional<v1::Job> Store::Impl::find(std::int64_t id) {
  Query q(db, "SELECT " DEM_JOB_COLUMNS " FROM jobs WHERE id = ?1");
  q.i64(1, id);
  if (!q.step()) return std::nullopt;
  return job_from_row(q);
}

v1::Job Store::Impl::load(std::int64_t id) {
  auto job = find(id);
  if (!job) throw not_found(id);
  return *std::move(job);
}

v1::JobSpec Store::Impl::spec_of(std::int64_t id) {
  Query q(db, "SELECT spec FROM jobs WHERE id = ?1");
  q.i64(1, id);
  if (!q.step()) throw StoreError("job " + std::to_string(id) + " vanished");
  return parse<v1::JobSpec>(q.col_blob(0), "spec", id);
}

std::string Store::Impl::spec_key(std::int64_t id) {
  Query q(db, "SELECT coalesce(bounds_key, '') FROM jobs WHERE id = ?1");
  q.i64(1, id);
  return q.step() ? q.col_text(0) : std::string();
}

v1::Job Store::get_job(std::int64_t id) {
  std::lock_guard lock(impl_->mu);
  return impl_->load(id);
}

std::int64_t Store::job_count() {
  std::lock_guard lock(impl_->mu);
  Query q(impl_->db, "SELECT count(*) FROM jobs");
  return q.step() ? q.col_i64(0) : 0;
}

std::map<v1::JobState, std::int64_t> Store::job_counts_by_state() {
  std::lock_guard lock(impl_->mu);
  return counts_by_state<v1::JobState>(impl_->db, "SELECT state, count(*) FROM jobs GROUP BY state",
                                       v1::JobState_MAX, v1::JobState_IsValid);
}

std::map<v1::CampaignState, std::int64_t> Store::campaign_counts_by_state() {
  std::lock_guard lock(impl_->mu);
  return counts_by_state<v1::CampaignState>(impl_->db, "SELECT state, count(*) FROM campaigns GROUP BY state",
                                            v1::CampaignState_MAX, v1::CampaignState_IsValid);
}

JobPage Store::list_jobs(const JobFilter& filter, int page_size, const std::string& page_token, bool newest_first) {
  if (page_size < 0 || page_size > kMaxPageSize)
    throw RequestError(Code::InvalidArgument, "page_size = " + std::to_string(page_size) + ": allowed 0 (default " +
                                                  std::to_string(kDefaultPageSize) + ") to " +
                                                  std::to_string(kMaxPageSize));
  if (page_size == 0) page_size = kDefaultPageSize;
  // An unknown enum value would match no job: say so instead of an empty page.
  if (!v1::JobState_IsValid(filter.state))
    throw RequestError(Code::InvalidArgument, "state = " + std::to_string(filter.state) +
                                                  ": allowed 0 (every state) or a JobState");
  if (!v1::JobKind_IsValid(filter.kind))
    throw RequestError(Code::InvalidArgument, "kind = " + std::to_string(filter.kind) +
                                                  ": allowed 0 (every kind) or a JobKind");
  std::int64_t after = 0;
  if (!page_token.empty()) {
    bool ok = page_token.size() <= 18;
    for (char c : page_token) ok = ok && c >= '0' && c <= '9';
    if (ok) after = std::stoll(page_token);
    if (!ok || after <= 0)
      throw RequestError(Code::InvalidArgument, "page_token = " + shown_text(page_token) + ": not a token from ListJobs");
  }
  JobPage page;
  std::lock_guard lock(impl_->mu);
  // Oldest first: the ids after the token's; newest first: the ids before it (no token: from the newest).
  Query q(impl_->db, newest_first
                         ? "SELECT " DEM_JOB_COLUMNS
                           " FROM jobs WHERE (?1 = 0 OR id < ?1) AND (?2 = 0 OR state = ?2) AND (?3 = 0 OR kind = ?3) "
                           "AND (?4 = '' OR sweep = ?4) ORDER BY id DESC LIMIT ?5"
                         : "SELECT " DEM_JOB_COLUMNS
                           " FROM jobs WHERE id > ?1 AND (?2 = 0 OR state = ?2) AND (?3 = 0 OR kind = ?3) "
                           "AND (?4 = '' OR sweep = ?4) ORDER BY id LIMIT ?5");
  q.i64(1, after).i64(2, filter.state).i64(3, filter.kind).text(4, filter.sweep).i64(5, page_size + 1);
  while (q.step()) {
    if (static_cast<int>(page.jobs.size()) == page_size) {
      page.next_page_token = std::to_string(page.jobs.back().id());
      break;
    }
    page.jobs.push_back(job_from_row(q));
  }
  return page;
}

std::vector<v1::Sample> Store::samples_after(std::int64_t id, std::int64_t after_seq, int limit) {
  std::vector<v1::Sample> out;
  std::lock_guard lock(impl_->mu);
  Query q(impl_->db, "SELECT data FROM samples WHERE job_id = ?1 AND seq > ?2 ORDER BY seq LIMIT ?3");
  q.i64(1, id).i64(2, after_seq).i64(3, limit > 0 ? limit : -1);
  while (q.step()) out.push_back(parse<v1::Sample>(q.col_blob(0), "sample", id));
  return out;
}

JobResults Store::results(std::int64_t id) {
  JobResults r;
  std::lock_guard lock(impl_->mu);  // the job and its samples agree: every write takes this lock too
  r.job = impl_->load(id);
  {
    Query q(impl_->db, "SELECT result_json FROM jobs WHERE id = ?1");
    q.i64(1, id);
    if (q.step() && r.job.state() == v1::JOB_STATE_SUCCEEDED) r.result_json = q.col_text(0);
  }
  {
    Query q(impl_->db, "SELECT data FROM samples WHERE job_id = ?1 ORDER BY seq");
    q.i64(1, id);
    while (q.step()) r.samples.push_back(parse<v1::Sample>(q.col_blob(0), "sample", id));
  }
  return r;
}

std::vector<v1::Sweep> Store::list_sweeps() {
  std::vector<v1::Sweep> out;
  std::lock_guard lock(impl_->mu);
  Query q(impl_->db,
          "SELECT name, create_time_ms, (SELECT count(*) FROM jobs WHERE jobs.sweep = sweeps.name) "
          "FROM sweeps ORDER BY name");
  while (q.step()) {
    v1::Sweep& s = out.emplace_back();
    s.set_name(q.col_text(0));
    s.set_create_time_ms(q.col_i64(1));
    s.set_jobs(static_cast<std::int32_t>(q.col_i64(2)));
  }
  return out;
}

}  // namespace dem::server
