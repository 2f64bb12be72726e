// The report's pictures (OpenCV, PNG): expert activation by skill, the predicted-skill
// timeline against the annotation, and latency per expert.
#include <algorithm>
#include <map>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <string>
#include <vector>

#include "profile.h"

namespace smodp::profile {
namespace {

const cv::Scalar kInk(30, 30, 30), kPaper(255, 255, 255), kGrid(200, 200, 200);
constexpr int kFont = cv::FONT_HERSHEY_SIMPLEX;

void text(cv::Mat& m, const std::string& s, int x, int y, double scale = 0.4,
          const cv::Scalar& c = kInk) {
  cv::putText(m, s, {x, y}, kFont, scale, c, 1, cv::LINE_AA);
}

int text_width(const std::string& s, double scale = 0.4) {
  int base = 0;
  return cv::getTextSize(s, kFont, scale, 1, &base).width;
}

// A colour per label, well apart in hue (BGR).
cv::Scalar label_colour(int i) {
  cv::Mat hsv(1, 1, CV_8UC3, cv::Scalar((i * 47) % 180, 170, 220)), bgr;
  cv::cvtColor(hsv, bgr, cv::COLOR_HSV2BGR);
  const auto p = bgr.at<cv::Vec3b>(0, 0);
  return cv::Scalar(p[0], p[1], p[2]);
}

// Viridis-like colour of v in [0, 1].
cv::Scalar heat(double v) {
  cv::Mat g(1, 1, CV_8UC1, cv::Scalar(std::clamp(v, 0.0, 1.0) * 255)), c;
  cv::applyColorMap(g, c, cv::COLORMAP_VIRIDIS);
  const auto p = c.at<cv::Vec3b>(0, 0);
  return cv::Scalar(p[0], p[1], p[2]);
}

}  // namespace

bool draw_skill_heatmap(const nlohmann::ordered_json& r, const std::string& path) {
  const auto& skills = r["routing"]["skills"];
  const auto& cols = r["routing"]["columns"];
  if (skills.empty() || cols.empty()) return false;
  const int E = r["model"]["n_experts"].get<int>();
  const int cw = 34, ch = 22;
  int label_w = 0;
  for (const auto& s : skills)
    label_w = std::max(label_w, text_width(s["skill"].get<std::string>()));
  const int x0 = label_w + 16, y0 = 58;
  const int w = x0 + cw * static_cast<int>(cols.size()) + 70, h = y0 + ch * skills.size() + 30;
  cv::Mat m(h, w, CV_8UC3, kPaper);
  text(m, "expert activation probability by " + r["routing"]["grouped_by"].get<std::string>(), 8,
       16, 0.45);
  for (size_t j = 0; j < cols.size(); ++j) {
    const int x = x0 + cw * static_cast<int>(j);
    if (j % E == 0) text(m, "layer " + std::to_string(j / E), x + 2, 36, 0.38);
    text(m, "E" + std::to_string(j % E), x + 9, 52, 0.38);
  }
  for (size_t i = 0; i < skills.size(); ++i) {
    const int y = y0 + ch * static_cast<int>(i);
    const std::string label = skills[i]["skill"].get<std::string>();
    text(m, label, x0 - 8 - text_width(label), y + 15);
    const auto& a = skills[i]["activation"];
    for (size_t j = 0; j < a.size(); ++j) {
      const double v = a[j].get<double>();
      const int x = x0 + cw * static_cast<int>(j);
      cv::rectangle(m, {x, y}, {x + cw - 1, y + ch - 1}, heat(v), cv::FILLED);
      char buf[16];
      std::snprintf(buf, sizeof(buf), "%.2f", v);
      text(m, buf, x + 3, y + 15, 0.33, v > 0.6 ? kInk : kPaper);
    }
  }
  for (size_t j = E; j < cols.size(); j += E) {  // layer separators
    const int x = x0 + cw * static_cast<int>(j);
    cv::line(m, {x, y0}, {x, y0 + ch * static_cast<int>(skills.size())}, kPaper, 2);
  }
  // Colour bar.
  const int bx = w - 50, by = y0, bh = ch * static_cast<int>(skills.size());
  for (int k = 0; k < bh; ++k)
    cv::line(m, {bx, by + k}, {bx + 12, by + k}, heat(1.0 - static_cast<double>(k) / bh));
  text(m, "1", bx + 16, by + 10, 0.35);
  text(m, "0", bx + 16, by + bh, 0.35);
  return cv::imwrite(path, m);
}

bool draw_skill_timeline(const Session& s, const std::string& path) {
  // The source with the most chunks (one demo or episode).
  std::map<std::string, std::vector<const ChunkRecord*>> by;
  for (const auto& rec : s.records()) by[rec.source].push_back(&rec);
  const std::vector<const ChunkRecord*>* best = nullptr;
  for (const auto& [src, v] : by)
    if (!best || v.size() > best->size()) best = &v;
  if (!best || best->empty()) return false;
  const auto& recs = *best;
  std::vector<std::string> labels;
  auto index = [&](const std::string& l) {
    for (size_t i = 0; i < labels.size(); ++i)
      if (labels[i] == l) return static_cast<int>(i);
    labels.push_back(l);
    return static_cast<int>(labels.size() - 1);
  };
  const auto& view = s.view();
  auto predicted = [&](const ChunkRecord* r) {
    return r->predicted >= 0 ? std::string(view.skill(r->predicted).label) : std::string("?");
  };
  for (const auto* r : recs) {
    if (!r->annotated.empty()) index(r->annotated);
    index(predicted(r));
  }
  const int t_end = recs.back()->time_step + std::max(1, s.config().n_exec);
  const int x0 = 90, w = 760, band = 26;
  const int legend_rows = (static_cast<int>(labels.size()) + 1) / 2;
  const int h = 40 + 2 * (band + 12) + 24 + 18 * legend_rows + 10;
  cv::Mat m(h, x0 + w + 20, CV_8UC3, kPaper);
  text(m, "predicted skill vs annotation: " + recs.front()->source, 8, 16, 0.45);
  auto xpos = [&](int t) { return x0 + static_cast<int>(static_cast<double>(t) / t_end * w); };
  const bool annotated = std::any_of(recs.begin(), recs.end(),
                                     [](const ChunkRecord* r) { return !r->annotated.empty(); });
  for (int row = 0; row < 2; ++row) {
    const int y = 32 + row * (band + 12);
    text(m, row == 0 ? "annotated" : "predicted", 8, y + 17);
    for (size_t i = 0; i < recs.size(); ++i) {
      const int t1 = i + 1 < recs.size() ? recs[i + 1]->time_step : t_end;
      const std::string l = row == 0 ? recs[i]->annotated : predicted(recs[i]);
      if (l.empty()) continue;
      cv::rectangle(m, {xpos(recs[i]->time_step), y}, {xpos(t1), y + band}, label_colour(index(l)),
                    cv::FILLED);
    }
    cv::rectangle(m, {x0, y}, {x0 + w, y + band}, kGrid, 1);
    if (row == 0 && !annotated) text(m, "(no annotation)", x0 + 8, y + 17);
  }
  const int ya = 32 + 2 * (band + 12);
  for (int t = 0; t <= t_end; t += std::max(1, t_end / 10 / 10 * 10 + 10)) {
    cv::line(m, {xpos(t), ya - 10}, {xpos(t), ya - 6}, kInk);
    text(m, std::to_string(t), xpos(t) - 6, ya + 6, 0.33);
  }
  text(m, "step", x0 + w - 24, ya + 18, 0.35);
  for (size_t i = 0; i < labels.size(); ++i) {
    const int x = 8 + static_cast<int>(i % 2) * 430, y = ya + 26 + 18 * static_cast<int>(i / 2);
    cv::rectangle(m, {x, y - 10}, {x + 14, y + 2}, label_colour(static_cast<int>(i)), cv::FILLED);
    text(m, labels[i], x + 20, y);
  }
  return cv::imwrite(path, m);
}

bool draw_expert_latency(const nlohmann::ordered_json& r, const std::string& path) {
  const auto& ex = r["experts"];
  if (ex.empty()) return false;
  double top = 0;
  for (const auto& x : ex) top = std::max(top, x["time_us"]["p99"].get<double>());
  if (top <= 0) top = 1;
  const int n = static_cast<int>(ex.size()), bw = 26, x0 = 56, y0 = 30, ph = 220;
  const int w = x0 + n * (bw + 6) + 20, h = y0 + ph + 50;
  cv::Mat m(h, w, CV_8UC3, kPaper);
  text(m, "latency per expert call (us): bar mean, tick p99", 8, 16, 0.45);
  for (int k = 0; k <= 4; ++k) {
    const int y = y0 + ph - ph * k / 4;
    cv::line(m, {x0, y}, {w - 10, y}, kGrid);
    char buf[24];
    std::snprintf(buf, sizeof(buf), "%.0f", top * k / 4);
    text(m, buf, 8, y + 4, 0.33);
  }
  for (int i = 0; i < n; ++i) {
    const auto& x = ex[i];
    const int l = x["layer"].get<int>(), e = x["expert"].get<int>();
    const double mean = x["time_us"]["mean"].get<double>(), p99 = x["time_us"]["p99"].get<double>();
    const int bx = x0 + 4 + i * (bw + 6);
    const int yb = y0 + ph - static_cast<int>(ph * mean / top);
    cv::rectangle(m, {bx, yb}, {bx + bw, y0 + ph}, label_colour(l), cv::FILLED);
    const int yp = y0 + ph - static_cast<int>(ph * p99 / top);
    cv::line(m, {bx, yp}, {bx + bw, yp}, kInk, 2);
    text(m, "E" + std::to_string(e), bx + 5, y0 + ph + 14, 0.35);
    if (e == 0) text(m, "L" + std::to_string(l), bx + 5, y0 + ph + 30, 0.35);
  }
  return cv::imwrite(path, m);
}

}  // namespace smodp::profile
