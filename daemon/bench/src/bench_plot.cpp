#include "bench_plot.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <map>
#include <stdexcept>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "gonio/base/names.h"

namespace gonio::bench {

namespace {

constexpr int kPanelW = 520, kPanelH = 340, kLeft = 62, kRight = 14, kTop = 30, kBottom = 42;
// One colour per strategy (BGR), in the order strategies first appear.
const cv::Scalar kColours[] = {{40, 40, 200}, {200, 80, 30}, {40, 150, 40}, {170, 50, 170}, {0, 150, 200}};
const cv::Scalar kInk(40, 40, 40), kGrid(225, 225, 225), kFloor(150, 150, 150);

struct Axes {
  double x0, x1, y0, y1;
  cv::Point at(double x, double y) const {
    const double u = (x - x0) / (x1 - x0), v = (y - y0) / (y1 - y0);
    return {kLeft + static_cast<int>(std::lround(u * (kPanelW - kLeft - kRight))),
            kTop + static_cast<int>(std::lround((1 - v) * (kPanelH - kTop - kBottom)))};
  }
};

std::string number(double v) {
  char s[32];
  std::snprintf(s, sizeof s, std::abs(v) >= 100 ? "%.0f" : std::abs(v) >= 1 ? "%.1f" : "%.3f", v);
  return s;
}

void text(cv::Mat& m, const std::string& s, cv::Point p, double scale = 0.42) {
  cv::putText(m, s, p, cv::FONT_HERSHEY_SIMPLEX, scale, kInk, 1, cv::LINE_AA);
}

// A panel's frame; x ticks at `ticks`, or at quarters of the range where there are none.
cv::Mat frame(const std::string& title, const std::string& xlabel, const Axes& a, std::vector<double> ticks = {}) {
  cv::Mat m(kPanelH, kPanelW, CV_8UC3, cv::Scalar(255, 255, 255));
  const bool quarters = ticks.empty() || ticks.size() > 12;
  if (quarters) ticks.clear();
  for (int k = 0; k <= 4; ++k) {
    const double y = a.y0 + (a.y1 - a.y0) * k / 4;
    cv::line(m, a.at(a.x0, y), a.at(a.x1, y), kGrid);
    text(m, number(y), {4, a.at(a.x0, y).y + 4}, 0.38);
    if (quarters) ticks.push_back(a.x0 + (a.x1 - a.x0) * (0.05 + 0.9 * k / 4));
  }
  for (double x : ticks) text(m, number(x), {a.at(x, a.y0).x - 8, kPanelH - kBottom + 16}, 0.38);
  cv::rectangle(m, a.at(a.x0, a.y1), a.at(a.x1, a.y0), kInk);
  text(m, title, {kLeft, 20}, 0.48);
  text(m, xlabel, {kPanelW / 2 - 40, kPanelH - 8});
  return m;
}

Axes range(const std::vector<double>& xs, const std::vector<double>& ys) {
  Axes a{*std::min_element(xs.begin(), xs.end()), *std::max_element(xs.begin(), xs.end()), 0.0,
         *std::max_element(ys.begin(), ys.end())};
  if (!(a.x1 > a.x0)) a.x0 -= 1, a.x1 += 1;
  const double pad = 0.05 * (a.x1 - a.x0);
  a.x0 -= pad;
  a.x1 += pad;
  a.y1 = a.y1 > 0 ? a.y1 * 1.1 : 1.0;
  return a;
}

}  // namespace

void write_bench_png(const std::string& path, const std::vector<Cell>& cells) {
  std::vector<std::string> materials;
  std::vector<planner::Strategy> strategies;
  for (const auto& c : cells) {
    if (std::find(materials.begin(), materials.end(), c.material) == materials.end()) materials.push_back(c.material);
    if (std::find(strategies.begin(), strategies.end(), c.strategy) == strategies.end())
      strategies.push_back(c.strategy);
  }
  std::vector<cv::Mat> rows;
  for (const auto& material : materials) {
    std::vector<const Cell*> mine;
    std::vector<double> xs, ys, secs;
    for (const auto& c : cells)
      if (c.material == material && c.failure.empty()) {
        mine.push_back(&c);
        xs.push_back(c.views);
        ys.push_back(std::max(c.error_all, c.floor_all));
        secs.push_back(c.scan_seconds());
      }
    cv::Mat left, right;
    if (mine.empty()) {
      left = frame(material + ": every cell failed", "views", {0, 1, 0, 1});
      right = frame("", "scan seconds", {0, 1, 0, 1});
    } else {
      const Axes a = range(xs, ys), b = range(secs, ys);
      std::vector<double> view_ticks(xs);
      std::sort(view_ticks.begin(), view_ticks.end());
      view_ticks.erase(std::unique(view_ticks.begin(), view_ticks.end()), view_ticks.end());
      left = frame(material + ": held-out error, every valid pixel", "views", a, view_ticks);
      right = frame("against the scan's seconds (motion + capture + fit)", "scan seconds", b);
      std::map<int, std::vector<double>> floor;
      for (const Cell* c : mine) floor[c->views].push_back(c->floor_all);
      cv::Point last(-1, -1);
      for (const auto& [v, f] : floor) {  // the floor, dashed
        double m = 0;
        for (double x : f) m += x / f.size();
        const cv::Point p = a.at(v, m);
        if (last.x >= 0)
          for (int k = 0; k < 10; k += 2)
            cv::line(left, last + (p - last) * k / 10, last + (p - last) * (k + 1) / 10, kFloor, 1, cv::LINE_AA);
        last = p;
      }
      for (std::size_t s = 0; s < strategies.size(); ++s) {
        const cv::Scalar colour = kColours[s % std::size(kColours)];
        std::map<int, std::vector<double>> by_views;
        for (const Cell* c : mine)
          if (c->strategy == strategies[s]) {
            by_views[c->views].push_back(c->error_all);
            cv::circle(right, b.at(c->scan_seconds(), c->error_all), 3, colour, cv::FILLED, cv::LINE_AA);
          }
        cv::Point prev(-1, -1);
        for (const auto& [v, e] : by_views) {
          double m = 0;
          for (double x : e) m += x / e.size();
          const auto [lo, hi] = std::minmax_element(e.begin(), e.end());
          cv::line(left, a.at(v, *lo), a.at(v, *hi), colour, 1, cv::LINE_AA);
          const cv::Point p = a.at(v, m);
          cv::circle(left, p, 3, colour, cv::FILLED, cv::LINE_AA);
          if (prev.x >= 0) cv::line(left, prev, p, colour, 2, cv::LINE_AA);
          prev = p;
        }
        const cv::Point key(kPanelW - 120, kTop + 16 + 16 * static_cast<int>(s));
        cv::line(left, key, key + cv::Point(18, 0), colour, 2);
        cv::putText(left, std::string(base::enum_name(strategies[s])), key + cv::Point(24, 4), cv::FONT_HERSHEY_SIMPLEX,
                    0.42, colour, 1, cv::LINE_AA);
      }
      const cv::Point key(kPanelW - 120, kTop + 16 + 16 * static_cast<int>(strategies.size()));
      cv::line(left, key, key + cv::Point(18, 0), kFloor, 1);
      text(left, "model floor", key + cv::Point(24, 4));
    }
    cv::Mat row;
    cv::hconcat(left, right, row);
    rows.push_back(row);
  }
  cv::Mat out;
  if (rows.empty())
    out = cv::Mat(kPanelH, 2 * kPanelW, CV_8UC3, cv::Scalar(255, 255, 255));
  else
    cv::vconcat(rows, out);
  if (!cv::imwrite(path, out)) throw std::runtime_error("cannot write '" + path + "'");
}

}  // namespace gonio::bench
