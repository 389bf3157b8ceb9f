#pragma once
// CLI11's parse for demctl and dem-worker: help and version on stdout (exit 0), CLI11's own usage
// errors as one line naming the program, the flag and what is allowed (exit 2).
#include <CLI/CLI.hpp>
#include <optional>
#include <sstream>
#include <string>

#include "dem/text.hpp"

namespace dem::cli {

/// The parse stopped: what to print on stdout and stderr, and the exit status.
struct ParseStop {
  int exit_code = 0;
  std::string out_text;  ///< help, version
  std::string err_text;  ///< "PROGRAM: ...\n" on a usage error
};

/// Parses argv on `app`. Returns nothing when the command line went through CLI11 (the program checks
/// the values), else where it stopped. `program` opens every message ("demctl"); `help` is the help
/// named for a flag at the end of the line without its value ("demctl run --help").
inline std::optional<ParseStop> parse(CLI::App& app, int argc, const char* const* argv, const std::string& program,
                                      const std::string& help) {
  try {
    app.parse(argc, argv);
    return std::nullopt;
  } catch (const CLI::Success& e) {  // --help, --help-all, --version
    std::ostringstream out, err;
    ParseStop stop;
    stop.exit_code = app.exit(e, out, err);
    stop.out_text = out.str();
    return stop;
  } catch (const CLI::ArgumentMismatch& e) {
    // "--out: 1 required TEXT missing": a flag at the end of the line without its value.
    const std::string what = one_line(e.what());
    const std::string flag = what.substr(0, what.find(':'));
    return ParseStop{2, "",
                     what.find("missing") != std::string::npos
                         ? program + ": " + flag + " has no value: allowed " + flag + " VALUE (see " + help + ")\n"
                         : program + ": " + what + ": allowed " + flag + " once, with one value\n"};
  } catch (const CLI::ParseError& e) {
    return ParseStop{2, "", program + ": " + one_line(e.what()) + ": allowed usage as in " + program + " --help\n"};
  }
}

}  // namespace dem::cli
