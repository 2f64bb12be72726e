#include "contact_sheet.h"

#include <filesystem>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

namespace smodp::sim {
namespace {

constexpr int kCell = 128;  // frames are shown at this size, whatever the camera resolution

cv::Mat to_bgr(const std::vector<uint8_t>& rgb, int size) {
  cv::Mat m(size, size, CV_8UC3, const_cast<uint8_t*>(rgb.data()));
  cv::Mat out;
  cv::cvtColor(m, out, cv::COLOR_RGB2BGR);
  cv::resize(out, out, cv::Size(kCell, kCell), 0, 0, cv::INTER_NEAREST);
  return out;
}

// Writes `text` in the box, wrapping at spaces so long skill names stay readable.
void put_wrapped(cv::Mat& img, const std::string& text, int x, int y, int width) {
  const double scale = 0.36;
  std::string line, word;
  int yy = y;
  auto flush = [&]() {
    if (line.empty()) return;
    cv::putText(img, line, cv::Point(x, yy), cv::FONT_HERSHEY_SIMPLEX, scale,
                cv::Scalar(255, 255, 255), 1, cv::LINE_AA);
    yy += 13;
    line.clear();
  };
  for (size_t i = 0; i <= text.size(); ++i) {
    if (i == text.size() || text[i] == ' ') {
      const std::string cand = line.empty() ? word : line + " " + word;
      int base = 0;
      if (cv::getTextSize(cand, cv::FONT_HERSHEY_SIMPLEX, scale, 1, &base).width > width &&
          !line.empty()) {
        flush();
        line = word;
      } else {
        line = cand;
      }
      word.clear();
    } else {
      word.push_back(text[i]);
    }
  }
  flush();
}

}  // namespace

SheetStrip::SheetStrip(const std::string& dir, int index, const std::string& title)
    : dir_(dir), title_(title), index_(index) {}

void SheetStrip::add(const std::vector<uint8_t>& a, const std::vector<uint8_t>& b, int size,
                     int step, const std::string& skill) {
  if (step % kEvery != 0 || static_cast<int>(frames_.size()) >= kFrames || a.empty()) return;
  frames_.push_back({a, b, size, step, skill});
}

void SheetStrip::finish(bool success) {
  if (frames_.empty()) return;
  const int label_h = 44, title_h = 20;
  cv::Mat strip(title_h + 2 * kCell + label_h, kFrames * kCell, CV_8UC3, cv::Scalar(30, 30, 30));
  cv::putText(strip, title_ + (success ? "  [success]" : "  [failure]"), cv::Point(4, 14),
              cv::FONT_HERSHEY_SIMPLEX, 0.45,
              success ? cv::Scalar(120, 230, 120) : cv::Scalar(110, 110, 240), 1, cv::LINE_AA);
  for (size_t i = 0; i < frames_.size(); ++i) {
    const auto& f = frames_[i];
    const int x = static_cast<int>(i) * kCell;
    to_bgr(f.top, f.size).copyTo(strip(cv::Rect(x, title_h, kCell, kCell)));
    to_bgr(f.bottom, f.size).copyTo(strip(cv::Rect(x, title_h + kCell, kCell, kCell)));
    put_wrapped(strip, "t=" + std::to_string(f.step) + " " + f.skill, x + 3,
                title_h + 2 * kCell + 12, kCell - 6);
  }
  cv::imwrite(dir_ + "/strip_" + std::to_string(index_) + ".png", strip);
}

void assemble_contact_sheet(const std::string& dir, const std::string& path, int strips) {
  std::vector<cv::Mat> rows;
  for (int i = 0; i < strips; ++i) {
    const std::string strip = dir + "/strip_" + std::to_string(i) + ".png";
    if (!std::filesystem::exists(strip)) continue;  // fewer episodes than strips
    cv::Mat m = cv::imread(strip);
    if (!m.empty()) rows.push_back(m);
  }
  if (!rows.empty()) {
    cv::Mat sheet;
    cv::vconcat(rows, sheet);
    cv::imwrite(path, sheet);
  }
  std::filesystem::remove_all(dir);
}

}  // namespace smodp::sim
