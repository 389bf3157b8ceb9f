#pragma once
// CLI11's parse for demctl and dem-worker: help and version on stdout (exit 0), CLI11's own usage
// errors as one line naming the program, the flag and what is allowed (exit 2).
#include <CLI/CLI.hpp>
#include <sstream>
#include <string>

#include "dem/text.hpp"

namespace dem::cli {

/// What a program prints and its exit status when it stops before doing anything (help, version, a
/// usage error); the parse results of demctl and dem-worker are made of it.
struct EarlyExit {
  int exit_code = 0;
  std::string out_text;  ///< for stdout (help, version)
  std::string err_text;  ///< for stderr: "PROGRAM: ...\n" on a usage error
};

/// Parses argv on `app`: true when the command line went through CLI11 (the program checks the values
/// next), else false with `early` filled. `program` opens every message ("demctl"); `help` is the help
/// named for a flag at the end of the line without its value ("demctl run --help").
inline bool parse(CLI::App& app, int argc, const char* const* argv, const std::string& program, const std::string& help,
                  EarlyExit& early) {
  try {
    app.parse(argc, argv);
    return true;
  } catch (const CLI::Success& e) {  // --help, --help-all, --version
    std::ostringstream out, err;
    early.exit_code = app.exit(e, out, err);
    early.out_text = out.str();
  } catch (const CLI::ArgumentMismatch& e) {
    // "--out: 1 required TEXT missing": a flag at the end of the line without its value.
    const std::string what = one_line(e.what());
    const std::string flag = what.substr(0, what.find(':'));
    early.exit_code = 2;
    early.err_text = what.find("missing") != std::string::npos
                        ? program + ": " + flag + " has no value: allowed " + flag + " VALUE (see " + help + ")\n"
                        : program + ": " + what + ": allowed " + flag + " once, with one value\n";
  } catch (const CLI::ParseError& e) {
    early.exit_code = 2;
    early.err_text = program + ": " + one_line(e.what()) + ": allowed usage as in " + program + " --help\n";
  }
  return false;
}

}  // namespace dem::cli
