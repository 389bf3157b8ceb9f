#pragma once
// Text for XML documents (the .vtp/.pvd snapshots, demctl's SVG plots).
#include <string>

namespace dem {

/// "&", "<", ">", '"', "'" escaped for element text and attribute values; control characters other
/// than tab and newline (not allowed in XML 1.0) dropped.
inline std::string xml_escape(const std::string& text) {
  std::string out;
  out.reserve(text.size());
  for (char c : text) {
    switch (c) {
      case '&': out += "&amp;"; break;
      case '<': out += "&lt;"; break;
      case '>': out += "&gt;"; break;
      case '"': out += "&quot;"; break;
      case '\'': out += "&apos;"; break;
      default:
        if (static_cast<unsigned char>(c) < 0x20 && c != '\t' && c != '\n') break;
        out += c;
    }
  }
  return out;
}

}  // namespace dem
