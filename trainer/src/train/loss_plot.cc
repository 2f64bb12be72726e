#include <algorithm>
#include <cmath>

#include "loss_log.h"

#ifdef SMODP_TRAINER_OPENCV
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#endif

namespace smodp::trainer {

#ifndef SMODP_TRAINER_OPENCV
bool plot_losses(const std::vector<LossRow>&, const std::string&) {
  return false;
}
#else

namespace {

struct Series {
  const char* name;
  double LossTerms::*field;
  cv::Scalar colour;  // BGR
};

// A step of 1, 2 or 5 times a power of ten giving about `n` ticks over `span`.
double nice_step(double span, int n) {
  const double raw = span / n;
  const double p = std::pow(10.0, std::floor(std::log10(raw)));
  for (double m : {1.0, 2.0, 5.0})
    if (m * p >= raw) return m * p;
  return 10 * p;
}

std::string tick_label(double v) {
  char buf[32];
  std::snprintf(buf, sizeof(buf), "%g", v);
  return buf;
}

}  // namespace

bool plot_losses(const std::vector<LossRow>& rows, const std::string& png_path) {
  const Series series[] = {
      {"total", &LossTerms::total, {0, 0, 0}},      {"diff", &LossTerms::diff, {200, 90, 30}},
      {"lb", &LossTerms::lb, {40, 160, 40}},        {"inter", &LossTerms::inter, {30, 30, 210}},
      {"intra", &LossTerms::intra, {170, 60, 170}},
  };
  const int W = 900, Hh = 560, left = 80, right = 150, top = 40, bottom = 60;
  cv::Mat img(Hh, W, CV_8UC3, cv::Scalar(255, 255, 255));
  const int pw = W - left - right, ph = Hh - top - bottom;

  double x0 = rows.empty() ? 0 : static_cast<double>(rows.front().step);
  double x1 = rows.empty() ? 1 : static_cast<double>(rows.back().step);
  if (x1 <= x0) x1 = x0 + 1;
  double lo = INFINITY, hi = -INFINITY;
  for (const auto& r : rows)
    for (const auto& s : series) {
      const double v = r.terms.*s.field;
      if (v > 0 && std::isfinite(v)) {
        lo = std::min(lo, v);
        hi = std::max(hi, v);
      }
    }
  if (!(lo <= hi)) lo = 0.1, hi = 1;
  double d0 = std::floor(std::log10(lo)), d1 = std::ceil(std::log10(hi));
  if (d1 <= d0) d1 = d0 + 1;
  const auto px = [&](double step) {
    return left + static_cast<int>(std::lround((step - x0) / (x1 - x0) * pw));
  };
  const auto py = [&](double v) {
    return top + static_cast<int>(std::lround((d1 - std::log10(v)) / (d1 - d0) * ph));
  };
  const auto font = cv::FONT_HERSHEY_SIMPLEX;
  const cv::Scalar grid(225, 225, 225), axis(0, 0, 0);

  // Decades, with 2x and 5x lines when only a few decades are shown.
  for (double d = d0; d <= d1; d += 1) {
    for (double m : {1.0, 2.0, 5.0}) {
      const double v = m * std::pow(10.0, d);
      if (std::log10(v) > d1 + 1e-9 || (m != 1.0 && d1 - d0 > 3)) continue;
      const int y = py(v);
      cv::line(img, {left, y}, {left + pw, y}, grid, 1);
      cv::putText(img, tick_label(v), {8, y + 5}, font, 0.42, axis, 1, cv::LINE_AA);
    }
  }
  const double xs = nice_step(x1 - x0, 8);
  for (double s = std::ceil(x0 / xs) * xs; s <= x1 + 1e-9; s += xs) {
    const int x = px(s);
    cv::line(img, {x, top}, {x, top + ph}, grid, 1);
    cv::line(img, {x, top + ph}, {x, top + ph + 5}, axis, 1);
    cv::putText(img, tick_label(s), {x - 12, top + ph + 22}, font, 0.42, axis, 1, cv::LINE_AA);
  }
  cv::rectangle(img, {left, top}, {left + pw, top + ph}, axis, 1);
  cv::putText(img, "step", {left + pw / 2 - 15, Hh - 15}, font, 0.5, axis, 1, cv::LINE_AA);
  cv::putText(img, "training loss (log scale)", {left, 25}, font, 0.6, axis, 1, cv::LINE_AA);

  int legend_y = top + 10;
  for (const auto& s : series) {
    std::vector<cv::Point> pts;
    for (const auto& r : rows) {
      const double v = r.terms.*s.field;
      if (v > 0 && std::isfinite(v)) pts.emplace_back(px(static_cast<double>(r.step)), py(v));
    }
    if (pts.size() == 1) cv::circle(img, pts[0], 2, s.colour, cv::FILLED);
    if (pts.size() > 1) cv::polylines(img, pts, false, s.colour, 1, cv::LINE_AA);
    const int lx = left + pw + 15;
    cv::line(img, {lx, legend_y}, {lx + 25, legend_y}, s.colour, 2);
    cv::putText(img, s.name, {lx + 32, legend_y + 5}, font, 0.5, axis, 1, cv::LINE_AA);
    legend_y += 24;
  }
  return cv::imwrite(png_path, img);
}

#endif

}  // namespace smodp::trainer
