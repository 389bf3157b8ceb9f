#pragma once
// Who makes a request, for the owner rule: jobs, sweeps, experiments and campaigns belong to the
// token that made them (its name). A submit token acts only on what it owns; admin, and every caller
// of a server without tokens, on everything. Reading is not owned: read sees everything.
#include <string>

#include "request_error.hpp"

namespace dem::server {

struct Caller {
  std::string name;         ///< the token's name; "" on a server without tokens
  bool acts_on_all = true;  ///< admin, or a server without tokens

  /// A token that acts only on what it owns (submit without admin).
  static Caller owner_only(std::string name) { return {std::move(name), false}; }
  bool may_act_on(const std::string& owner) const { return acts_on_all || owner == name; }
};

/// PERMISSION_DENIED unless `by` may act on `what` ("job 3", "sweep \"s\"") owned by `owner`.
inline void require_owner(const Caller& by, const std::string& owner, const std::string& what) {
  if (by.may_act_on(owner)) return;
  throw RequestError(RequestError::Code::PermissionDenied,
                     what + " belongs to token '" + owner + "': token '" + by.name +
                         "' may act only on what it owns (an admin token acts on everything)");
}

}  // namespace dem::server
