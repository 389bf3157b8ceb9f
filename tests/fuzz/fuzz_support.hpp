#pragma once
// What every libFuzzer target here checks of a refusal: abort (a finding) with the target's name,
// and refused_well for the server's request checks.
#include <cstdio>
#include <cstdlib>
#include <string>

#include "request_error.hpp"

namespace dem::fuzz {

/// A finding: prints "TARGET: WHAT DETAIL" and aborts (libFuzzer keeps the input as crash-*).
[[noreturn]] inline void fail(const char* target, const char* what, const std::string& detail = {}) {
  std::fprintf(stderr, "%s: %s %s\n", target, what, detail.c_str());
  std::abort();
}

/// Runs `check`; true when it refused with RequestError(InvalidArgument) whose message names what is
/// allowed and is at most 4 kB (and, when `printable`, holds no control character). Any other
/// refusal is a finding; any other exception escapes and aborts the run.
template <class F>
bool refused_well(const char* target, F&& check, bool printable) {
  try {
    check();
    return false;
  } catch (const dem::server::RequestError& e) {
    if (e.code() != dem::server::RequestError::Code::InvalidArgument) fail(target, "not InvalidArgument:", e.what());
    const std::string msg = e.what();
    if (msg.find("allowed") == std::string::npos) fail(target, "no allowed range in:", msg);
    if (msg.size() > 4096) fail(target, "message too long:", msg.substr(0, 200));
    if (printable)
      for (unsigned char c : msg)
        if (c < 0x20 || c == 0x7f) fail(target, "control character in:", msg.substr(0, 200));
    return true;
  }
}

}  // namespace dem::fuzz
