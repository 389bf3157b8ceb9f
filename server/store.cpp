// Opening the store and what its concerns share: the clock, how a job is named, and delivering a
// write's effects (store_impl.hpp).
#include <chrono>
#include <iostream>
#include <stdexcept>

#include "convert.hpp"
#include "store_impl.hpp"
#include "store_schema.hpp"

namespace dem::server {

std::int64_t unix_ms() {
  using namespace std::chrono;
  return duration_cast<milliseconds>(system_clock::now().time_since_epoch()).count();
}

const char* kind_text(v1::JobKind kind) {
  try {
    return dem::job_kind_name(wire::from_proto(kind));
  } catch (const std::invalid_argument&) {
    return "unknown";
  }
}

std::string job_label(std::int64_t id, v1::JobKind kind) {
  return "job " + std::to_string(id) + " (" + kind_text(kind) + ")";
}

RequestError not_found(std::int64_t id) {
  return RequestError(RequestError::Code::NotFound, "job " + std::to_string(id) + " not found");
}

void Store::Impl::deliver(const Effects& fx) const {
  for (const std::string& line : fx.log) {
    if (options.log) {
      options.log(line);
    } else {
      std::cerr << "dem-server: " << line << std::endl;
    }
  }
  if (options.on_change && (!fx.change.jobs.empty() || fx.change.queued)) options.on_change(fx.change);
}

Store::Store(const std::string& path, StoreOptions options) : impl_(std::make_unique<Impl>(path, std::move(options))) {
  configure(impl_->db);
  migrate(impl_->db, path);
}

Store::~Store() = default;

int Store::schema_version() {
  std::lock_guard lock(impl_->mu);
  return user_version(impl_->db);
}

std::int64_t Store::lease_timeout_ms() const { return impl_->options.lease_timeout_ms; }
std::int64_t Store::max_checkpoint_bytes() const { return impl_->options.max_checkpoint_bytes; }
const SubmissionLimits& Store::limits() const { return impl_->options.limits; }

}  // namespace dem::server
