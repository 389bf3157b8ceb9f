#pragma once
// demctl's command line: CLI11's parse of argv on the app its commands were added to (command.hpp),
// then the checks of the command given. Nothing here throws for bad user input.
#include <CLI/CLI.hpp>
#include <string>
#include <vector>

#include "cli_parse.hpp"
#include "command.hpp"

namespace demctl {

/// The command to run, or an exit (help, version, a usage error "demctl: ...") with its text.
struct ParseResult : dem::cli::EarlyExit {
  Run run;  ///< empty: exit with exit_code
};

/// Parses argv on `app`, whose `commands` were added in --help order, and checks the command given.
/// CLI11 starts a command at any word naming one, even after another command (`demctl watch 5 jobs`
/// parses both): then the first of `first_when_several` given is the one checked and run, the others
/// (with their arguments) are ignored; commands not listed there come after, in --help order.
ParseResult parse_command_line(CLI::App& app, const std::vector<Command>& commands,
                               const std::vector<std::string>& first_when_several, int argc, const char* const* argv);

}  // namespace demctl
