#include "cli_support.hpp"

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstdlib>
#include <system_error>
#include <utility>

#include "job_flags.hpp"

namespace demctl {

CLI::App* add_command(CLI::App& parent, const std::string& name, const std::string& help) {
  CLI::App* app = parent.add_subcommand(name, help);
  app->allow_extras();
  return app;
}

std::string command_path(const CLI::App* app) {
  std::string path;
  for (; app->get_parent() != nullptr; app = app->get_parent())
    path = app->get_name() + (path.empty() ? "" : " " + path);
  return path;
}

std::string command_words(const CLI::App* app) {
  const CLI::App* root = app;
  while (root->get_parent() != nullptr) root = root->get_parent();
  const std::string path = command_path(app);
  return root->get_name() + (path.empty() ? "" : " " + path);
}

std::optional<std::string> first_extra(const CLI::App* app) {
  const std::vector<std::string> extras = app->remaining();
  if (extras.empty()) return std::nullopt;
  return extras.front();
}

std::optional<std::string> extra_word(const CLI::App* app) {
  const auto extra = first_extra(app);
  if (extra && !extra->empty() && (*extra)[0] != '-') return extra;
  return std::nullopt;
}

std::string joined(const std::vector<std::string>& items, const std::string& separator) {
  std::string out;
  for (const std::string& item : items) out += (out.empty() ? "" : separator) + item;
  return out;
}

std::string unknown_message(const std::string& arg, const std::string& where) {
  if (!arg.empty() && arg[0] == '-') {
    return "unknown flag " + arg + " for '" + where + "': allowed flags are listed by '" + where + " --help'";
  }
  return "unexpected argument '" + arg + "' for '" + where + "': allowed only flags, see '" + where + " --help'";
}

void reject_extras(const CLI::App* app) {
  if (auto extra = first_extra(app)) throw UsageError(unknown_message(*extra, command_words(app)));
}

TextOption::TextOption(CLI::App* app, const std::string& name, const std::string& help, const std::string& type)
    : option(app->add_option(name, text, help)) {
  if (!type.empty()) option->type_name(type);
}

FormatFlag::FormatFlag(CLI::App* app, std::vector<std::string> choices)
    : choices_(std::move(choices)),
      flag_(app, "--format", "output format: " + joined(choices_, "|"), joined(choices_, "|")) {}

std::string FormatFlag::value() const {
  if (!flag_.given()) return choices_.front();
  for (const std::string& c : choices_)
    if (flag_.text == c) return c;
  throw UsageError(bad_flag("--format", flag_.text, joined(choices_, ", ")));
}

void check_name(const std::string& flag, const std::string& name) {
  const bool ok = !name.empty() && name.size() <= 100 && std::all_of(name.begin(), name.end(), [](char c) {
    return std::isalnum(static_cast<unsigned char>(c)) || c == '.' || c == '_' || c == '-';
  });
  if (!ok) throw UsageError(bad_flag(flag, "'" + name + "'", "1..100 characters of A-Z a-z 0-9 . _ -"));
}

std::int64_t parse_integer(const std::string& name, const std::string& text, std::int64_t lo,
                           const std::string& allowed) {
  std::int64_t v = 0;
  const auto [ptr, ec] = std::from_chars(text.data(), text.data() + text.size(), v);
  if (text.empty() || ec != std::errc() || ptr != text.data() + text.size() || v < lo) {
    throw UsageError(bad_flag(name, text, allowed));
  }
  return v;
}

double parse_real(const std::string& flag, const std::string& text, const std::string& allowed, bool (*ok)(double)) {
  errno = 0;
  char* end = nullptr;
  const double v = std::strtod(text.c_str(), &end);
  if (text.empty() || end == text.c_str() || *end != '\0' || !std::isfinite(v) || errno == ERANGE || !ok(v))
    throw UsageError(bad_flag(flag, text.empty() ? "''" : text, allowed));
  return v;
}

Run check_first_given(const CLI::App* group, const std::vector<Command>& subcommands, const std::string& none_given) {
  const auto given =
      std::find_if(subcommands.begin(), subcommands.end(), [](const Command& c) { return c.app->parsed(); });
  if (given == subcommands.end()) throw UsageError(none_given);
  reject_extras(group);
  return given->check();
}

Command command_group(CLI::App* group, std::vector<Command> subcommands, std::function<std::string()> none_given) {
  return {group,
          [group, subcommands = std::move(subcommands), none_given = std::move(none_given)] {
            return check_first_given(group, subcommands, none_given());
          },
          {}};
}

std::string no_command_message(const CLI::App* group, const std::string& allowed) {
  const std::string name = command_path(group);
  const auto word = extra_word(group);
  const std::string what = word ? "unknown command '" + name + " " + *word + "'" : name + " needs a command";
  return what + ": allowed " + allowed + " (see demctl " + name + " --help)";
}

}  // namespace demctl
