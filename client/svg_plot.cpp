#include "svg_plot.hpp"

#include <fcntl.h>
#include <poll.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <limits>
#include <stdexcept>
#include <system_error>

#include "file_write.hpp"

namespace demctl::svg {

namespace {

const char* const kPalette[] = {"#000000", "#d62728", "#1f77b4", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b"};

std::string num(double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.2f", v);
  return buf;
}

}  // namespace

double nice_step(double span, int target) {
  if (!(span > 0.0) || !std::isfinite(span)) return 1.0;
  if (target < 1) target = 1;
  const double raw = span / target;
  const double mag = std::pow(10.0, std::floor(std::log10(raw)));
  const double f = raw / mag;
  const double nice = f < 1.5 ? 1.0 : f < 3.5 ? 2.0 : f < 7.5 ? 5.0 : 10.0;
  return nice * mag;
}

Axis nice_axis(double min, double max, int target, double margin) {
  Axis a;
  if (!std::isfinite(min) || !std::isfinite(max)) {
    min = 0.0;
    max = 1.0;
  }
  if (min > max) std::swap(min, max);
  double span = max - min;
  if (span <= 0.0) {
    const double pad = min == 0.0 ? 1.0 : std::abs(min) * 0.1;
    min -= pad;
    max += pad;
    span = max - min;
  }
  // The step suits the span with its margins; the ends are the multiples of it at or beyond the data
  // (so data from 0 to 20 gets the axis 0..20, not -5..25), or within 2 % of a step inside it (so a
  // q of -0.009 kPa at eps1 = 0 on a 1 kPa step does not add a whole step below 0).
  a.step = nice_step(span * (1.0 + 2.0 * margin), target);
  a.lo = std::floor(min / a.step + 0.02) * a.step;
  a.hi = std::ceil(max / a.step - 0.02) * a.step;
  if (!(a.hi > a.lo)) a.hi = a.lo + a.step;
  const long n = std::lround((a.hi - a.lo) / a.step);
  for (long i = 0; i <= n && i <= 1000; ++i) {
    double v = a.lo + static_cast<double>(i) * a.step;
    if (std::abs(v) < a.step * 1e-9) v = 0.0;  // no "-0" or 1e-17
    a.ticks.push_back(v);
  }
  return a;
}

std::string tick_label(double value, double step) {
  char buf[64];
  const double mag = std::abs(value) > std::abs(step) ? std::abs(value) : std::abs(step);
  if (mag >= 1e6 || (step > 0 && step < 1e-4)) {
    std::snprintf(buf, sizeof buf, "%g", value);
    return buf;
  }
  int decimals = 0;
  if (step > 0.0 && step < 1.0) decimals = static_cast<int>(std::ceil(-std::log10(step) - 1e-9));
  if (std::abs(value) < step * 1e-9) value = 0.0;
  std::snprintf(buf, sizeof buf, "%.*f", decimals, value);
  return buf;
}

std::string render_svg(const std::vector<Panel>& panels, int width, int height) {
  width = std::max(width, 100);
  height = std::max(height, 100);
  std::string s;
  s += "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n";
  s += "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"" + std::to_string(width) + "\" height=\"" +
       std::to_string(height) + "\" viewBox=\"0 0 " + std::to_string(width) + " " + std::to_string(height) +
       "\" font-family=\"sans-serif\" font-size=\"12\">\n";
  s += "<rect x=\"0\" y=\"0\" width=\"" + std::to_string(width) + "\" height=\"" + std::to_string(height) +
       "\" fill=\"#ffffff\"/>\n";
  const std::size_t n = std::max<std::size_t>(panels.size(), 1);
  const double pw = static_cast<double>(width) / static_cast<double>(n);
  for (std::size_t p = 0; p < panels.size(); ++p) {
    const Panel& panel = panels[p];
    const double ox = pw * static_cast<double>(p);
    const double left = ox + 70, right = ox + pw - 20, top = 40, bottom = height - 55.0;
    double xmin = std::numeric_limits<double>::infinity(), xmax = -xmin, ymin = xmin, ymax = -xmin;
    for (const Series& se : panel.series) {
      const std::size_t m = std::min(se.x.size(), se.y.size());
      for (std::size_t i = 0; i < m; ++i) {
        if (!std::isfinite(se.x[i]) || !std::isfinite(se.y[i])) continue;
        xmin = std::min(xmin, se.x[i]);
        xmax = std::max(xmax, se.x[i]);
        ymin = std::min(ymin, se.y[i]);
        ymax = std::max(ymax, se.y[i]);
      }
    }
    const Axis ax = nice_axis(xmin, xmax), ay = nice_axis(ymin, ymax);
    const auto X = [&](double v) { return left + (v - ax.lo) / (ax.hi - ax.lo) * (right - left); };
    const auto Y = [&](double v) { return bottom - (v - ay.lo) / (ay.hi - ay.lo) * (bottom - top); };
    s += "<g class=\"panel\">\n";
    s += "<text x=\"" + num((left + right) / 2) + "\" y=\"24\" text-anchor=\"middle\" font-size=\"14\">" +
         xml_escape(panel.title) + "</text>\n";
    // Grid and ticks.
    for (double t : ax.ticks) {
      s += "<line x1=\"" + num(X(t)) + "\" y1=\"" + num(top) + "\" x2=\"" + num(X(t)) + "\" y2=\"" + num(bottom) +
           "\" stroke=\"#e0e0e0\"/>\n";
      s += "<line x1=\"" + num(X(t)) + "\" y1=\"" + num(bottom) + "\" x2=\"" + num(X(t)) + "\" y2=\"" +
           num(bottom + 5) + "\" stroke=\"#000000\"/>\n";
      s += "<text class=\"xtick\" x=\"" + num(X(t)) + "\" y=\"" + num(bottom + 18) + "\" text-anchor=\"middle\">" +
           xml_escape(tick_label(t, ax.step)) + "</text>\n";
    }
    for (double t : ay.ticks) {
      s += "<line x1=\"" + num(left) + "\" y1=\"" + num(Y(t)) + "\" x2=\"" + num(right) + "\" y2=\"" + num(Y(t)) +
           "\" stroke=\"#e0e0e0\"/>\n";
      s += "<line x1=\"" + num(left - 5) + "\" y1=\"" + num(Y(t)) + "\" x2=\"" + num(left) + "\" y2=\"" + num(Y(t)) +
           "\" stroke=\"#000000\"/>\n";
      s += "<text class=\"ytick\" x=\"" + num(left - 8) + "\" y=\"" + num(Y(t) + 4) + "\" text-anchor=\"end\">" +
           xml_escape(tick_label(t, ay.step)) + "</text>\n";
    }
    s += "<rect x=\"" + num(left) + "\" y=\"" + num(top) + "\" width=\"" + num(right - left) + "\" height=\"" +
         num(bottom - top) + "\" fill=\"none\" stroke=\"#000000\"/>\n";
    if (ay.lo < 0 && ay.hi > 0)
      s += "<line x1=\"" + num(left) + "\" y1=\"" + num(Y(0)) + "\" x2=\"" + num(right) + "\" y2=\"" + num(Y(0)) +
           "\" stroke=\"#808080\"/>\n";
    s += "<text x=\"" + num((left + right) / 2) + "\" y=\"" + num(height - 15.0) + "\" text-anchor=\"middle\">" +
         xml_escape(panel.xlabel) + "</text>\n";
    const double ylx = ox + 18, yly = (top + bottom) / 2;
    s += "<text x=\"" + num(ylx) + "\" y=\"" + num(yly) + "\" text-anchor=\"middle\" transform=\"rotate(-90 " +
         num(ylx) + " " + num(yly) + ")\">" + xml_escape(panel.ylabel) + "</text>\n";
    // Series.
    std::size_t legend_row = 0, legend_rows = 0;
    double legend_w = 0;
    for (const Series& se : panel.series)
      if (!se.label.empty()) {
        ++legend_rows;
        legend_w = std::max(legend_w, 50.0 + 7.0 * static_cast<double>(text_length(se.label)));
      }
    const bool at_right = panel.legend == Corner::TopRight || panel.legend == Corner::BottomRight;
    const bool at_bottom = panel.legend == Corner::BottomLeft || panel.legend == Corner::BottomRight;
    const double lx = at_right ? std::max(left, right - legend_w) : left;
    const double ly0 = at_bottom ? bottom - 16.0 * static_cast<double>(legend_rows) - 4 : top;
    // The legend's box is drawn last (over the curves): its entries are collected meanwhile.
    std::string legend;
    for (std::size_t k = 0; k < panel.series.size(); ++k) {
      const Series& se = panel.series[k];
      const std::string color =
          se.style.color.empty() ? kPalette[k % (sizeof kPalette / sizeof kPalette[0])] : se.style.color;
      const std::string stroke = "fill=\"none\" stroke=\"" + xml_escape(color) + "\" stroke-width=\"" +
                                 num(se.style.width) + "\"" +
                                 (se.style.dashed ? " stroke-dasharray=\"6 4\"" : "");
      const std::size_t m = std::min(se.x.size(), se.y.size());
      std::string points;
      const auto flush = [&] {
        if (!points.empty())
          s += "<polyline class=\"series\" data-series=\"" + std::to_string(k) + "\" " + stroke + " points=\"" +
               points + "\"/>\n";
        points.clear();
      };
      for (std::size_t i = 0; i < m; ++i) {
        if (!std::isfinite(se.x[i]) || !std::isfinite(se.y[i])) {
          flush();
          continue;
        }
        if (!points.empty()) points += ' ';
        points += num(X(se.x[i])) + "," + num(Y(se.y[i]));
      }
      flush();
      if (se.style.markers) {
        for (std::size_t i = 0; i < m; ++i) {
          if (!std::isfinite(se.x[i]) || !std::isfinite(se.y[i])) continue;
          s += "<circle cx=\"" + num(X(se.x[i])) + "\" cy=\"" + num(Y(se.y[i])) + "\" r=\"2\" fill=\"" +
               xml_escape(color) + "\"/>\n";
        }
      }
      if (!se.label.empty()) {
        const double ly = ly0 + 14 + 16.0 * static_cast<double>(legend_row++);
        legend += "<g class=\"legend\"><line x1=\"" + num(lx + 10) + "\" y1=\"" + num(ly - 4) + "\" x2=\"" +
             num(lx + 34) + "\" y2=\"" + num(ly - 4) + "\" " + stroke + "/><text x=\"" + num(lx + 40) +
             "\" y=\"" + num(ly) + "\">" + xml_escape(se.label) + "</text></g>\n";
      }
    }
    if (legend_rows > 0) {
      s += "<rect class=\"legend-box\" x=\"" + num(lx + 4) + "\" y=\"" + num(ly0 + 2) + "\" width=\"" +
           num(std::min(legend_w, right - lx) - 8) + "\" height=\"" + num(16.0 * static_cast<double>(legend_rows) + 4) +
           "\" fill=\"#ffffff\" fill-opacity=\"0.85\" stroke=\"#c0c0c0\"/>\n" + legend;
    }
    s += "</g>\n";
  }
  s += "</svg>\n";
  return s;
}

std::size_t text_length(const std::string& utf8) {
  std::size_t n = 0;
  for (char c : utf8) n += (static_cast<unsigned char>(c) & 0xC0) != 0x80;
  return n;
}

std::optional<std::filesystem::path> find_program(const std::string& name) {
  if (name.empty()) return std::nullopt;
  if (name.find('/') != std::string::npos) {
    if (::access(name.c_str(), X_OK) == 0) return std::filesystem::path(name);
    return std::nullopt;
  }
  const char* env = std::getenv("PATH");
  const std::string path = env ? env : "/usr/local/bin:/usr/bin:/bin";
  std::size_t start = 0;
  for (;;) {
    const std::size_t colon = path.find(':', start);
    std::string dir = path.substr(start, colon == std::string::npos ? std::string::npos : colon - start);
    if (dir.empty()) dir = ".";
    const std::filesystem::path candidate = std::filesystem::path(dir) / name;
    std::error_code ec;
    if (std::filesystem::is_regular_file(candidate, ec) && ::access(candidate.c_str(), X_OK) == 0) return candidate;
    if (colon == std::string::npos) return std::nullopt;
    start = colon + 1;
  }
}

void svg_to_png(const std::string& svg, const std::filesystem::path& png, int width, int height,
                const std::filesystem::path& rsvg, double timeout_s) {
  const auto sys = [](const std::string& what) {
    return std::runtime_error(what + ": " + std::generic_category().message(errno));
  };
  const std::filesystem::path dir = png.has_parent_path() ? png.parent_path() : std::filesystem::path(".");
  RemoveOnExit in;
  {
    std::string tmpl = (dir / ".demctl-plot.XXXXXX.svg").string();
    const int fd = ::mkstemps(tmpl.data(), 4);
    if (fd < 0) throw sys("cannot create a temporary file in " + dir.string());
    in.path = tmpl;
    try {
      write_all(fd, svg, tmpl);
    } catch (...) {
      ::close(fd);
      throw;
    }
    if (::close(fd) != 0) throw sys("cannot write " + tmpl);
  }
  std::vector<std::string> args = {rsvg.string(), "--width", std::to_string(width), "--height",
                                   std::to_string(height), "--format", "png", "--output", png.string(), in.path};
  std::vector<char*> argv;
  for (std::string& a : args) argv.push_back(a.data());
  argv.push_back(nullptr);
  int pipefd[2];
  if (::pipe2(pipefd, O_CLOEXEC) != 0) throw sys("cannot create a pipe");
  const pid_t pid = ::fork();
  if (pid < 0) {
    const std::runtime_error e = sys("cannot start " + rsvg.string());
    ::close(pipefd[0]);
    ::close(pipefd[1]);
    throw e;
  }
  if (pid == 0) {
    const int devnull = ::open("/dev/null", O_RDWR);
    if (devnull >= 0) {
      ::dup2(devnull, 0);
      ::dup2(devnull, 1);
    }
    ::dup2(pipefd[1], 2);
    ::execv(argv[0], argv.data());
    const char msg[] = "cannot execute the program\n";
    [[maybe_unused]] const ssize_t w = ::write(2, msg, sizeof msg - 1);
    ::_exit(127);
  }
  ::close(pipefd[1]);
  // Its stderr until it closes it (it exits), within the time limit.
  std::string err;
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::duration<double>(timeout_s);
  bool timed_out = false;
  for (;;) {
    const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(deadline - std::chrono::steady_clock::now());
    if (left.count() <= 0) {
      timed_out = true;
      break;
    }
    pollfd p{pipefd[0], POLLIN, 0};
    const int r = ::poll(&p, 1, static_cast<int>(std::min<long long>(left.count(), 1000)));
    if (r < 0 && errno == EINTR) continue;
    if (r <= 0) continue;
    char buf[4096];
    const ssize_t n = ::read(pipefd[0], buf, sizeof buf);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) break;
    if (err.size() < 4096) err.append(buf, static_cast<std::size_t>(n));
  }
  ::close(pipefd[0]);
  if (timed_out) ::kill(pid, SIGKILL);
  int status = 0;
  while (::waitpid(pid, &status, 0) < 0 && errno == EINTR) {
  }
  if (timed_out) throw std::runtime_error(rsvg.string() + " took longer than " + std::to_string(static_cast<int>(timeout_s)) + " s");
  while (!err.empty() && (err.back() == '\n' || err.back() == '\r')) err.pop_back();
  for (char& c : err)
    if (c == '\n' || c == '\r') c = ' ';
  if (!WIFEXITED(status) || WEXITSTATUS(status) != 0) {
    throw std::runtime_error(rsvg.string() + " failed (" +
                             (WIFEXITED(status) ? "exit " + std::to_string(WEXITSTATUS(status))
                                                : "signal " + std::to_string(WTERMSIG(status))) +
                             ")" + (err.empty() ? "" : ": " + err));
  }
}

}  // namespace demctl::svg
