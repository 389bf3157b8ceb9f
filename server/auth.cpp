#include "auth.hpp"

#include <sys/stat.h>

#include <cctype>
#include <cerrno>
#include <cstring>
#include <fstream>
#include <set>
#include <sstream>

namespace dem::server {

namespace {

constexpr std::size_t kMinTokenLength = 32;
constexpr std::size_t kMaxTokenLength = 1024;
constexpr std::size_t kMaxNameLength = 64;
constexpr const char* kBearer = "Bearer ";

const std::pair<const char*, Role> kRoleNames[] = {
    {"submit", kRoleSubmit}, {"read", kRoleRead}, {"worker", kRoleWorker}, {"admin", kRoleAdmin}};

bool valid_name(const std::string& s) {
  if (s.empty() || s.size() > kMaxNameLength) return false;
  for (char c : s) {
    const bool ok = (c >= 'A' && c <= 'Z') || (c >= 'a' && c <= 'z') || (c >= '0' && c <= '9') || c == '.' ||
                    c == '_' || c == '-';
    if (!ok) return false;
  }
  return true;
}

bool blank(char c) { return c == ' ' || c == '\t' || c == '\r'; }

std::vector<std::string> fields_of(const std::string& line) {
  std::vector<std::string> out;
  std::size_t i = 0;
  while (i < line.size()) {
    while (i < line.size() && blank(line[i])) ++i;
    const std::size_t start = i;
    while (i < line.size() && !blank(line[i])) ++i;
    if (i > start) out.push_back(line.substr(start, i - start));
  }
  return out;
}

/// The roles each token kind adds: submit implies read.
RoleSet effective(RoleSet roles) { return (roles & kRoleSubmit) ? static_cast<RoleSet>(roles | kRoleRead) : roles; }

}  // namespace

std::string role_names(RoleSet roles) {
  std::string out;
  for (const auto& [name, role] : kRoleNames) {
    if (roles & role) out += (out.empty() ? "" : ",") + std::string(name);
  }
  return out.empty() ? "none" : out;
}

std::vector<TokenEntry> parse_tokens(const std::string& text, const std::string& source) {
  std::vector<TokenEntry> entries;
  std::map<std::string, int> name_line;
  std::istringstream in(text);
  std::string line;
  int number = 0;
  const auto fail = [&](const std::string& why) {
    throw TokenFileError(source + ":" + std::to_string(number) + ": " + why);
  };
  while (std::getline(in, line)) {
    ++number;
    const std::vector<std::string> f = fields_of(line);
    if (f.empty() || f[0][0] == '#') continue;
    if (f.size() != 3) {
      // The fields are not echoed: one of them may be a token.
      fail(std::to_string(f.size()) + (f.size() == 1 ? " field" : " fields") +
           ": allowed 'NAME ROLE[,ROLE...] TOKEN' (3 fields separated by blanks)");
    }
    TokenEntry e;
    e.name = f[0];
    if (!valid_name(e.name)) fail("name: allowed 1 to 64 characters of [A-Za-z0-9._-]");
    if (auto it = name_line.find(e.name); it != name_line.end())
      fail("name '" + e.name + "' already used on line " + std::to_string(it->second));
    std::size_t start = 0;
    const std::string& roles = f[1];
    for (;;) {
      const std::size_t comma = roles.find(',', start);
      const std::string r = roles.substr(start, comma == std::string::npos ? std::string::npos : comma - start);
      RoleSet bit = 0;
      for (const auto& [name, role] : kRoleNames)
        if (r == name) bit = role;
      if (bit == 0) {
        // A long unknown role may be a token in the wrong field: only short ones are echoed.
        const std::string shown = r.size() <= 12 ? " '" + r + "'" : "";
        fail("token '" + e.name + "': unknown role" + shown + ": allowed submit, read, worker, admin");
      }
      e.roles |= bit;
      if (comma == std::string::npos) break;
      start = comma + 1;
    }
    e.token = f[2];
    if (e.token.size() < kMinTokenLength || e.token.size() > kMaxTokenLength) {
      fail("token '" + e.name + "': " + std::to_string(e.token.size()) + " characters: allowed " +
           std::to_string(kMinTokenLength) + " to " + std::to_string(kMaxTokenLength) +
           " (e.g. openssl rand -hex 32)");
    }
    for (unsigned char c : e.token) {
      if (c < 0x21 || c > 0x7e) fail("token '" + e.name + "': allowed only printable ASCII without blanks");
    }
    for (const TokenEntry& other : entries) {
      if (other.token == e.token) fail("token '" + e.name + "' is the same as token '" + other.name + "'");
    }
    name_line[e.name] = number;
    entries.push_back(std::move(e));
  }
  if (entries.empty()) throw TokenFileError(source + ": no tokens (a line is 'NAME ROLE[,ROLE...] TOKEN')");
  return entries;
}

std::vector<TokenEntry> load_token_file(const std::string& path, const std::function<void(const std::string&)>& warn) {
  struct stat st {};
  if (::stat(path.c_str(), &st) != 0) throw TokenFileError(path + ": " + std::strerror(errno));
  if (!S_ISREG(st.st_mode)) throw TokenFileError(path + ": not a regular file");
  if (st.st_mode & (S_IWGRP | S_IWOTH)) {
    throw TokenFileError(path + ": writable by group or others (anyone could add a token): chmod 600 " + path);
  }
  if ((st.st_mode & (S_IRGRP | S_IROTH)) && warn) {
    warn(path + ": readable by group or others: chmod 600 " + path);
  }
  std::ifstream in(path, std::ios::binary);
  if (!in) throw TokenFileError(path + ": cannot be read");
  std::ostringstream s;
  s << in.rdbuf();
  return parse_tokens(s.str(), path);
}

const std::map<std::string, Role>& method_roles() {
#define DEM_RPC_ROW(service, method, needed) {rpc::k##method.path, needed},
  static const std::map<std::string, Role> table = {DEM_RPC_METHODS(DEM_RPC_ROW)};
#undef DEM_RPC_ROW
  return table;
}

bool constant_time_equal(const std::string& a, const std::string& b) {
  // Every byte of `a` is compared (against b cycled), whatever b's length and wherever they differ.
  volatile unsigned char diff = a.size() == b.size() ? 0 : 1;
  const std::size_t nb = b.size();
  for (std::size_t i = 0; i < a.size(); ++i) {
    const unsigned char cb = nb == 0 ? 0 : static_cast<unsigned char>(b[i % nb]);
    diff = diff | static_cast<unsigned char>(static_cast<unsigned char>(a[i]) ^ cb);
  }
  return diff == 0 && nb == a.size();
}

Authorizer::Authorizer(std::vector<TokenEntry> tokens, std::function<void(const std::string&)> log)
    : tokens_(std::move(tokens)), log_(std::move(log)) {}

const TokenEntry* Authorizer::find(const std::string* authorization) const {
  if (authorization == nullptr) return nullptr;
  const std::string& h = *authorization;
  const std::size_t prefix = std::strlen(kBearer);
  if (h.size() <= prefix) return nullptr;
  for (std::size_t i = 0; i < prefix; ++i) {  // the scheme is case-insensitive (RFC 6750)
    if (std::tolower(static_cast<unsigned char>(h[i])) != std::tolower(static_cast<unsigned char>(kBearer[i])))
      return nullptr;
  }
  const std::string presented = h.substr(prefix);
  if (presented.size() > kMaxTokenLength) return nullptr;
  const TokenEntry* found = nullptr;
  for (const TokenEntry& e : tokens_) {  // no early exit: every token is compared
    if (constant_time_equal(presented, e.token) && found == nullptr) found = &e;
  }
  return found;
}

grpc::Status Authorizer::check_header(const std::string* authorization, const char* method, Caller* caller,
                                      const std::string& peer) const {
  if (open()) {
    if (caller) *caller = Caller{};
    return grpc::Status::OK;
  }
  if (caller) *caller = Caller::owner_only({});  // refused: owns nothing
  const auto refuse = [&](grpc::StatusCode code, const std::string& why) {
    if (log_) log_(std::string(method) + " refused: " + why + (peer.empty() ? "" : " (peer " + peer + ")"));
    return grpc::Status(code, why);
  };
  if (authorization == nullptr)
    return refuse(grpc::StatusCode::UNAUTHENTICATED, "no token: send metadata 'authorization: Bearer TOKEN'");
  const TokenEntry* e = find(authorization);
  if (e == nullptr) return refuse(grpc::StatusCode::UNAUTHENTICATED, "invalid token");
  const RoleSet roles = effective(e->roles);
  const auto& table = method_roles();
  const auto it = table.find(method);
  const RoleSet needed = it == table.end() ? static_cast<RoleSet>(kRoleAdmin) : static_cast<RoleSet>(it->second);
  if (!(roles & kRoleAdmin) && !(roles & needed)) {
    return refuse(grpc::StatusCode::PERMISSION_DENIED, std::string(method) + " needs role " + role_names(needed) +
                                                          " (or admin); token '" + e->name + "' has " +
                                                          role_names(e->roles));
  }
  if (caller) *caller = Caller{e->name, (roles & kRoleAdmin) != 0};
  return grpc::Status::OK;
}

bool Authorizer::permits(const std::string* authorization, const char* method) const {
  if (open()) return true;
  const TokenEntry* e = authorization ? find(authorization) : nullptr;
  if (e == nullptr) return false;
  const RoleSet roles = effective(e->roles);
  const auto& table = method_roles();
  const auto it = table.find(method);
  const RoleSet needed = it == table.end() ? static_cast<RoleSet>(kRoleAdmin) : static_cast<RoleSet>(it->second);
  return (roles & kRoleAdmin) || (roles & needed);
}

namespace {

/// The first `authorization` metadata value into `value`; false when there is none.
bool authorization_of(const grpc::ServerContext& context, std::string& value) {
  const auto& md = context.client_metadata();
  const auto it = md.find("authorization");
  if (it == md.end()) return false;
  value.assign(it->second.data(), it->second.size());
  return true;
}

}  // namespace

grpc::Status Authorizer::check(const grpc::ServerContext& context, const char* method, Caller* caller) const {
  if (open()) {
    if (caller) *caller = Caller{};
    return grpc::Status::OK;
  }
  std::string value;
  const bool has = authorization_of(context, value);
  return check_header(has ? &value : nullptr, method, caller, log_ ? context.peer() : std::string());
}

}  // namespace dem::server
