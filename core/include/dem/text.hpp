#pragma once
// Text helpers that core's messages and the service's (demctl, dem-server, dem-worker) share: one
// number format for every message, whitespace trimming, an error text as one line, a check for
// control characters.
#include <string>

namespace dem {

/// A number as every message shows it: 10 significant digits, as printf's %.10g ("2", "1.5e-05",
/// "nan", "inf").
std::string shown_number(double v);
/// `s` without its leading and trailing whitespace (std::isspace).
std::string trimmed(std::string s);
/// `s` trimmed, each line break as "; " and carriage returns dropped: a multi-line error text as one
/// line of a log or a terminal.
std::string one_line(std::string s);
/// True when `s` has no control characters (bytes below 0x20, DEL): text that may reach a log,
/// a listing or a terminal as it is.
bool printable(const std::string& s);

}  // namespace dem
