#pragma once
// A small, general SVG plot writer: panels side by side, each with its axes (nice ticks at
// 1, 2 or 5 x 10^k, ranges from the data with a margin), polylines, a title, axis labels and a legend.
// All text is XML-escaped. Used by `demctl campaign report` (curves.svg) and meant for `demctl plot`.
#include <string>
#include <vector>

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
/// it) each side, the ends the multiples of the step at or beyond the data; a zero span is widened
/// first. Non-finite input: [0, 1].
Axis nice_axis(double min, double max, int target = 5, double margin = 0.03);

/// A tick label: the value with as many decimals as `step` needs ("0.25", "-10", "1e+06").
std::string tick_label(double value, double step);

/// "&", "<", ">", '"', "'" escaped; other control characters dropped.
std::string xml_escape(const std::string& text);

/// The whole SVG document (width x height px), the panels left to right.
std::string render_svg(const std::vector<Panel>& panels, int width = 1000, int height = 420);

}  // namespace demctl::svg
