#include "command_line.hpp"

#include <algorithm>

#include "cli_support.hpp"
#include "job_flags.hpp"

namespace demctl {

namespace {

/// `commands` in the order they are looked for among those given.
std::vector<Command> by_precedence(std::vector<Command> commands, const std::vector<std::string>& first) {
  const auto rank = [&](const Command& c) {
    return std::find(first.begin(), first.end(), c.app->get_name()) - first.begin();
  };
  std::stable_sort(commands.begin(), commands.end(),
                   [&](const Command& a, const Command& b) { return rank(a) < rank(b); });
  return commands;
}

/// No command given: a misspelt one, or none at all.
std::string none_given_message(const CLI::App& app, const std::vector<Command>& commands) {
  std::vector<std::string> names, listed;
  for (const Command& c : commands) {
    names.push_back(c.app->get_name());
    listed.push_back(c.listed_as.empty() ? names.back() : c.listed_as);
  }
  if (const auto word = extra_word(&app))
    return "unknown command '" + *word + "': allowed " + joined(names, ", ") + " (see demctl --help)";
  return "a command is required: allowed " + joined(listed, ", ") + " (see demctl --help)";
}

}  // namespace

ParseResult parse_command_line(CLI::App& app, const std::vector<Command>& commands,
                               const std::vector<std::string>& first_when_several, int argc, const char* const* argv) {
  ParseResult r;
  if (!dem::cli::parse(app, argc, argv, "demctl", "demctl run --help", r)) return r;  // help, version, usage error
  try {
    r.run = check_first_given(&app, by_precedence(commands, first_when_several), none_given_message(app, commands));
  } catch (const UsageError& e) {
    r.exit_code = 2;
    r.err_text = std::string("demctl: ") + one_line(e.what()) + "\n";
  }
  return r;
}

}  // namespace demctl
