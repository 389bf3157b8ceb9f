#include "dem/text.hpp"

#include <algorithm>
#include <cctype>
#include <cstdio>

namespace dem {

std::string shown_number(double v) {
  char buf[40];
  std::snprintf(buf, sizeof buf, "%.10g", v);
  return buf;
}

std::string trimmed(std::string s) {
  const auto not_space = [](unsigned char c) { return !std::isspace(c); };
  s.erase(s.begin(), std::find_if(s.begin(), s.end(), not_space));
  s.erase(std::find_if(s.rbegin(), s.rend(), not_space).base(), s.end());
  return s;
}

std::string one_line(std::string s) {
  std::string r;
  for (char c : trimmed(std::move(s))) {
    if (c == '\n') {
      r += "; ";
    } else if (c != '\r') {
      r += c;
    }
  }
  return r;
}

bool printable(const std::string& s) {
  for (unsigned char c : s)
    if (c < 0x20 || c == 0x7f) return false;
  return true;
}

}  // namespace dem
