#pragma once
// What each demctl command's file provides (after CLI11's examples/subcom_in_files):
// `Command add_NAME_command(CLI::App& app)` registers the subcommand with its options; after parsing,
// the command that was given checks its flags and says what to run (demctl.cpp, command_line.hpp).
#include <CLI/CLI.hpp>
#include <functional>
#include <memory>
#include <string>
#include <utility>

namespace demctl {

/// What a command does once its flags were accepted: the exit status.
using Run = std::function<int()>;

/// A registered command (or one subcommand of a command, `experiment import`).
struct Command {
  CLI::App* app = nullptr;  ///< its subcommand; app->parsed() when it was given
  /// After parsing: checks the flags and returns what to run. A bad flag is a UsageError (exit 2)
  /// before anything is sent or written.
  std::function<Run()> check;
  /// How "a command is required: allowed ..." names it, when not by its name alone.
  std::string listed_as;
};

/// A command whose options live in a `Flags` built on CLI11 (CLI11 keeps pointers into it, so it stays
/// where it was made) with `CLI::App* app() const` and `Run check() const`.
template <class Flags, class... Args>
Command make_command(Args&&... args) {
  auto flags = std::make_shared<Flags>(std::forward<Args>(args)...);
  return {flags->app(), [flags] { return flags->check(); }, {}};
}

}  // namespace demctl
