#pragma once
// The scan report's picture: how the views went, one panel per series, drawn with OpenCV's plot
// module (report.png beside report.json).

#include <string>
#include <vector>

namespace gonio::fit {

struct ReportSeries {
  std::string title;                       // e.g. "rank fractions"
  std::vector<std::vector<double>> lines;  // each over the views, the same length
  double y_min = 0, y_max = 1;             // the panel's range (NaN: from the data)
};

// One panel per series, stacked, views along x. Throws std::runtime_error where the file cannot
// be written.
void write_report_png(const std::string& path, const std::vector<ReportSeries>& panels);

}  // namespace gonio::fit
