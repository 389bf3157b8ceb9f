#include "command_line.hpp"

#include <algorithm>

#include "cli_parse.hpp"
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
  std::string names, listed;
  for (const Command& c : commands) {
    const std::string name = c.app->get_name();
    names += (names.empty() ? "" : ", ") + name;
    listed += (listed.empty() ? "" : ", ") + (c.listed_as.empty() ? name : c.listed_as);
  }
  if (const auto word = extra_word(&app))
    return "unknown command '" + *word + "': allowed " + names + " (see demctl --help)";
  return "a command is required: allowed " + listed + " (see demctl --help)";
}

}  // namespace

ParseResult parse_command_line(CLI::App& app, const std::vector<Command>& commands,
                               const std::vector<std::string>& first_when_several, int argc, const char* const* argv) {
  ParseResult r;
  if (const auto stop = dem::cli::parse(app, argc, argv, "demctl", "demctl run --help")) {
    r.exit_code = stop->exit_code;
    r.out_text = stop->out_text;
    r.err_text = stop->err_text;
    return r;
  }
  try {
    r.run = check_first_given(&app, by_precedence(commands, first_when_several), none_given_message(app, commands));
  } catch (const UsageError& e) {
    r.exit_code = 2;
    r.err_text = std::string("demctl: ") + one_line(e.what()) + "\n";
  }
  return r;
}

}  // namespace demctl
