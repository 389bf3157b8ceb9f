#pragma once
// Small CLI11 helpers shared by demctl's commands: options read as text and checked after parsing (so
// that a bad value is one line naming the flag, the value and what is allowed), --format, stray
// arguments, and the choice among a command's subcommands.
#include <CLI/CLI.hpp>
#include <cstdint>
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include "command.hpp"

namespace demctl {

/// Adds subcommand `name` to `parent`, keeping the arguments it does not know (CLI11 would refuse them in its
/// own words) so that demctl's message names them (reject_extras).
CLI::App* add_command(CLI::App& parent, const std::string& name, const std::string& help);

/// The words of a command after the program's name: "sweep show".
std::string command_path(const CLI::App* app);
/// The words that call a command: "demctl sweep show" (the program: the name of the app at the root).
std::string command_words(const CLI::App* app);

/// The first argument a command did not recognise, if any.
std::optional<std::string> first_extra(const CLI::App* app);

/// The first argument a command did not recognise when it is a word, not a flag (a misspelt
/// subcommand), if any.
std::optional<std::string> extra_word(const CLI::App* app);

/// `items` with `separator` between them.
std::string joined(const std::vector<std::string>& items, const std::string& separator);

/// "unknown flag --x for 'WHERE': ... or "unexpected argument 'x' for 'WHERE': ...".
std::string unknown_message(const std::string& arg, const std::string& where);

/// Throws UsageError(unknown_message) when `app` has an unrecognised argument.
void reject_extras(const CLI::App* app);

/// An option or a positional argument (a name without dashes: ID, NAME, FILE), kept as text.
struct TextOption {
  /// `type`: the value's name in --help (empty: CLI11's TEXT).
  TextOption(CLI::App* app, const std::string& name, const std::string& help, const std::string& type = "");
  TextOption(const TextOption&) = delete;
  TextOption& operator=(const TextOption&) = delete;
  bool given() const { return option->count() > 0; }

  std::string text;
  CLI::Option* option;
};

/// A flag without a value (--force, --watch).
struct BoolFlag {
  BoolFlag(CLI::App* app, const std::string& name, const std::string& help) { app->add_flag(name, on, help); }
  BoolFlag(const BoolFlag&) = delete;
  BoolFlag& operator=(const BoolFlag&) = delete;

  bool on = false;
};

/// --format FORMAT; the first of its choices is the default.
class FormatFlag {
 public:
  FormatFlag(CLI::App* app, std::vector<std::string> choices);
  bool given() const { return flag_.given(); }
  /// The choice given, else the default; otherwise a UsageError listing the choices.
  std::string value() const;

 private:
  std::vector<std::string> choices_;
  TextOption flag_;
};

/// A name of an experiment or a sweep: 1..100 characters of [A-Za-z0-9._-]; otherwise a UsageError
/// naming `flag`.
void check_name(const std::string& flag, const std::string& name);

/// An integer >= `lo`; otherwise a UsageError "NAME = TEXT: allowed ALLOWED".
std::int64_t parse_integer(const std::string& name, const std::string& text, std::int64_t lo,
                           const std::string& allowed);
/// A finite number for which `ok` holds; otherwise a UsageError "FLAG = TEXT: allowed ALLOWED".
double parse_real(const std::string& flag, const std::string& text, const std::string& allowed, bool (*ok)(double));

/// The run of a command made of subcommands (`demctl experiment import|list|show`): the check of the
/// first of `subcommands` given, once `group` has no stray argument; none given: the UsageError
/// `none_given`.
Run check_first_given(const CLI::App* group, const std::vector<Command>& subcommands, const std::string& none_given);

/// A command made of subcommands, checked as check_first_given does; `none_given` makes the message.
Command command_group(CLI::App* group, std::vector<Command> subcommands, std::function<std::string()> none_given);

/// `group` given without one of its subcommands: "unknown command 'GROUP X': allowed ALLOWED (see demctl
/// GROUP --help)" for a word X, else "GROUP needs a command: ...".
std::string no_command_message(const CLI::App* group, const std::string& allowed);

}  // namespace demctl
