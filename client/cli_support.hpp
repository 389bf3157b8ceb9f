#pragma once
// Small CLI11 helpers shared by the `run` and the service commands' parsing.
#include <CLI/CLI.hpp>
#include <optional>
#include <string>

namespace demctl {

/// The first argument a command did not recognise, if any.
std::optional<std::string> first_extra(const CLI::App* app);

/// "unknown flag --x for 'WHERE': ..." or "unexpected argument 'x' for 'WHERE': ...".
std::string unknown_message(const std::string& arg, const std::string& where);

/// Throws UsageError(unknown_message) when `app` has an unrecognised argument.
void reject_extras(const CLI::App* app, const std::string& where);

}  // namespace demctl
