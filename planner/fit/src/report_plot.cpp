#include "gonio/fit/report_plot.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <fstream>
#include <limits>
#include <stdexcept>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/plot.hpp>

namespace gonio::fit {

namespace {

constexpr int kWidth = 640, kTitle = 22, kPanel = kTitle + 300;  // 300: the least height Plot2d draws

// Distinct line colours (BGR), the first for a series of one line.
const cv::Scalar kColours[] = {{40, 40, 40},   {200, 80, 30},  {40, 160, 40},
                               {30, 110, 220}, {170, 50, 170}, {0, 180, 200}};

cv::Mat panel(const ReportSeries& s) {
  double lo = s.y_min, hi = s.y_max;
  if (std::isnan(lo) || std::isnan(hi)) {
    lo = std::numeric_limits<double>::infinity();
    hi = -lo;
    for (const auto& l : s.lines)
      for (double v : l)
        if (std::isfinite(v)) lo = std::min(lo, v), hi = std::max(hi, v);
    if (!std::isfinite(lo)) lo = 0, hi = 1;  // no value at all: an empty panel
    if (!(hi > lo)) lo -= 0.5, hi += 0.5;
    const double pad = 0.05 * (hi - lo);
    lo -= pad;
    hi += pad;
  }
  cv::Mat out(kPanel, kWidth, CV_8UC3, cv::Scalar(255, 255, 255));
  std::size_t n = 0;
  for (const auto& l : s.lines) n = std::max(n, l.size());
  // One plot per line on the same axes; the lines laid over each other where they are drawn.
  for (std::size_t k = 0; k < s.lines.size(); ++k) {
    cv::Mat x(1, static_cast<int>(n), CV_64F), y(1, static_cast<int>(n), CV_64F);
    for (std::size_t i = 0; i < n; ++i) {
      x.at<double>(0, static_cast<int>(i)) = static_cast<double>(i + 1);
      const double v = i < s.lines[k].size() ? s.lines[k][i] : std::numeric_limits<double>::quiet_NaN();
      y.at<double>(0, static_cast<int>(i)) = std::isfinite(v) ? std::clamp(v, lo, hi) : lo;
    }
    cv::Ptr<cv::plot::Plot2d> p = cv::plot::Plot2d::create(x, y);
    p->setMinX(n > 1 ? 1.0 : 0.0);
    p->setMaxX(static_cast<double>(std::max<std::size_t>(n, 2)));
    p->setMinY(lo);
    p->setMaxY(hi);
    p->setPlotSize(kWidth, kPanel - kTitle);
    p->setPlotBackgroundColor(cv::Scalar(255, 255, 255));
    p->setPlotAxisColor(cv::Scalar(160, 160, 160));
    p->setPlotGridColor(cv::Scalar(225, 225, 225));
    p->setPlotTextColor(cv::Scalar(90, 90, 90));
    p->setPlotLineColor(kColours[k % std::size(kColours)]);
    p->setPlotLineWidth(2);
    p->setNeedPlotLine(true);
    p->setShowText(false);
    p->setInvertOrientation(true);  // y up
    cv::Mat drawn;
    p->render(drawn);
    cv::Mat area = out(cv::Rect(0, kTitle, kWidth, kPanel - kTitle));
    if (k == 0) {
      drawn.copyTo(area);
    } else {
      cv::Mat line;
      cv::inRange(drawn, kColours[k % std::size(kColours)], kColours[k % std::size(kColours)], line);
      drawn.copyTo(area, line);
    }
  }
  char range[64];
  std::snprintf(range, sizeof range, "  [%.3g, %.3g] over views 1-%zu", lo, hi, n);
  cv::putText(out, s.title + range, {6, 16}, cv::FONT_HERSHEY_SIMPLEX, 0.45, cv::Scalar(0, 0, 0), 1, cv::LINE_AA);
  return out;
}

}  // namespace

void write_report_png(const std::string& path, const std::vector<ReportSeries>& panels) {
  std::vector<cv::Mat> drawn;
  for (const auto& s : panels) drawn.push_back(panel(s));
  cv::Mat all;
  cv::vconcat(drawn, all);
  std::vector<std::uint8_t> png;
  if (!cv::imencode(".png", all, png)) throw std::runtime_error("cannot encode the report's plot");
  std::ofstream out(path, std::ios::binary);
  out.write(reinterpret_cast<const char*>(png.data()), static_cast<std::streamsize>(png.size()));
  if (!out.flush()) throw std::runtime_error("cannot write " + path);
}

}  // namespace gonio::fit
