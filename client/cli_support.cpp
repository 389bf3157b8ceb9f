#include "cli_support.hpp"

#include <vector>

#include "job_flags.hpp"

namespace demctl {

std::optional<std::string> first_extra(const CLI::App* app) {
  const std::vector<std::string> extras = app->remaining();
  if (extras.empty()) return std::nullopt;
  return extras.front();
}

std::string unknown_message(const std::string& arg, const std::string& where) {
  if (!arg.empty() && arg[0] == '-') {
    return "unknown flag " + arg + " for '" + where + "': allowed flags are listed by '" + where + " --help'";
  }
  return "unexpected argument '" + arg + "' for '" + where + "': allowed only flags, see '" + where + " --help'";
}

void reject_extras(const CLI::App* app, const std::string& where) {
  if (auto extra = first_extra(app)) throw UsageError(unknown_message(*extra, where));
}

}  // namespace demctl
