#pragma once
// A small, general SVG plot writer: panels side by side, each with its axes (nice ticks at
// 1, 2 or 5 x 10^k, ranges from the data with a margin), polylines, a title, axis labels and a legend.
// All text is XML-escaped. Used by `demctl campaign report` (curves.svg) and `demctl plot` (which also
// renders it to PNG with rsvg-convert: svg_to_png).
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include "dem/xml_text.hpp"

namespace demctl::svg {

struct Style {
  std::string color;    ///< any SVG colour; empty: the next of a default palette
  double width = 1.5;   ///< stroke width [px]
  bool dashed = false;
  bool markers = false; ///< a small circle at each point as well
};

struct Series {
  std::string label;    ///< legend entry (empty: not in the legend)
  std::vector<double> x, y;  ///< same length; non-finite points break the line
  Style style;
};

enum class Corner { TopLeft, TopRight, BottomLeft, BottomRight };

struct Panel {
  std::string title, xlabel, ylabel;
  std::vector<Series> series;
  Corner legend = Corner::TopLeft;  ///< where the legend goes inside the plot area
};

/// An axis: [lo, hi] and the tick values (multiples of `step`, a 1/2/5 x 10^k).
struct Axis {
  double lo = 0.0, hi = 1.0, step = 0.1;
  std::vector<double> ticks;
};

/// The nice step for `span` with about `target` intervals: 1, 2 or 5 x 10^k, the one nearest to
/// span / target (span <= 0: 1).
double nice_step(double span, int target = 5);
/// The axis for data in [min, max]: the nice step for the span widened by `margin` (a fraction of
/// it) each side, the ends the multiples of the step at or beyond the data (or less than 2 % of a
/// step inside it: a tiny overshoot does not add a step); a zero span is widened first. Non-finite
/// input: [0, 1].
Axis nice_axis(double min, double max, int target = 5, double margin = 0.03);

/// A tick label: the value with as many decimals as `step` needs ("0.25", "-10", "1e+06").
std::string tick_label(double value, double step);

/// "&", "<", ">", '"', "'" escaped; other control characters dropped (dem/xml_text.hpp).
using dem::xml_escape;

/// The whole SVG document (width x height px), the panels left to right. Each series' polylines
/// carry class="series" and data-series="K" (K its index in the panel, from 0); the legend entries
/// class="legend", on a white box behind them (class="legend-box").
std::string render_svg(const std::vector<Panel>& panels, int width = 1000, int height = 420);

/// Characters of a UTF-8 text (code points; for the legend's width).
std::size_t text_length(const std::string& utf8);

/// The executable `name` in $PATH (unset: /usr/local/bin:/usr/bin:/bin), or nullopt.
std::optional<std::filesystem::path> find_program(const std::string& name);

/// Renders `svg` to the PNG file `png` (width x height px) with the program `rsvg` (rsvg-convert),
/// run as a subprocess with an argv (no shell), the SVG on a temporary file beside `png`. `png` is
/// written as given (the caller renames it into place). Throws std::runtime_error with rsvg-convert's
/// message when it fails or takes longer than `timeout_s`.
void svg_to_png(const std::string& svg, const std::filesystem::path& png, int width, int height,
                const std::filesystem::path& rsvg, double timeout_s = 60.0);

}  // namespace demctl::svg
