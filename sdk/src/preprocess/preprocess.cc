#include "smodp/sdk/preprocess.h"

#include <cstring>
#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>

namespace smodp::sdk {
namespace {

struct Encoding {
  const char* name;
  int channels;
  int to_rgb;  // cv::cvtColor code, -1: already RGB
};

constexpr Encoding kEncodings[] = {
    {"rgb8", 3, -1},
    {"bgr8", 3, cv::COLOR_BGR2RGB},
    {"mono8", 1, cv::COLOR_GRAY2RGB},
    {"rgba8", 4, cv::COLOR_RGBA2RGB},
    {"bgra8", 4, cv::COLOR_BGRA2RGB},
};

const Encoding* find_encoding(const char* name) {
  for (const auto& e : kEncodings)
    if (name && std::strcmp(e.name, name) == 0) return &e;
  return nullptr;
}

}  // namespace

bool parse_crop_mode(const std::string& s, CropMode* out) {
  if (s == "center") {
    *out = CropMode::kCenter;
  } else if (s == "stretch") {
    *out = CropMode::kStretch;
  } else {
    return false;
  }
  return true;
}

const char* to_string(CropMode m) {
  return m == CropMode::kCenter ? "center" : "stretch";
}

std::string check_frame(const FrameView& in) {
  const Encoding* enc = find_encoding(in.encoding);
  if (!enc) return std::string("unsupported encoding '") + (in.encoding ? in.encoding : "") + "'";
  if (in.width <= 0 || in.height <= 0 || in.width > kMaxFrameSide || in.height > kMaxFrameSide)
    return "bad size " + std::to_string(in.width) + "x" + std::to_string(in.height);
  const size_t row = static_cast<size_t>(in.width) * enc->channels;
  if (in.step < 0 || static_cast<size_t>(in.step) < row)
    return "step " + std::to_string(in.step) + " < width * channels = " + std::to_string(row);
  // sensor_msgs/Image says data holds exactly step * height bytes.
  const size_t need = static_cast<size_t>(in.step) * in.height;
  if (!in.data || in.size != need)
    return "data has " + std::to_string(in.size) +
           " bytes, step * height = " + std::to_string(need);
  return "";
}

struct Preprocessor::Scratch {
  cv::Mat resized;  // source encoding, image_size square
  cv::Mat rgb;
};

Preprocessor::Preprocessor(const CameraOptions& opts) : opts_(opts), s_(new Scratch) {}
Preprocessor::~Preprocessor() = default;

bool Preprocessor::run(const FrameView& in, uint8_t* out, std::string* reason) {
  std::string why = check_frame(in);
  if (!why.empty()) {
    if (reason) *reason = std::move(why);
    return false;
  }
  const Encoding* enc = find_encoding(in.encoding);
  const int S = opts_.image_size;
  // A header over the caller's bytes (no copy); cv::Mat does not write through it.
  const cv::Mat src(in.height, in.width, CV_8UC(enc->channels), const_cast<uint8_t*>(in.data),
                    static_cast<size_t>(in.step));
  cv::Rect roi(0, 0, in.width, in.height);
  if (opts_.crop == CropMode::kCenter) {
    const int side = std::min(in.width, in.height);
    roi = cv::Rect((in.width - side) / 2, (in.height - side) / 2, side, side);
  }
  const cv::Mat cropped = src(roi);
  const cv::Mat* cur = &cropped;
  if (cropped.cols != S || cropped.rows != S) {
    // INTER_AREA averages the source pixels under each output pixel (no aliasing when
    // shrinking a large camera frame); for enlargement OpenCV falls back to bilinear.
    cv::resize(cropped, s_->resized, cv::Size(S, S), 0, 0, cv::INTER_AREA);
    cur = &s_->resized;
  }
  cv::Mat dst(S, S, CV_8UC3, out);
  if (enc->to_rgb >= 0) {
    cv::cvtColor(*cur, s_->rgb, enc->to_rgb);
    cur = &s_->rgb;
  }
  if (opts_.flip_vertical)
    cv::flip(*cur, dst, 0);
  else
    cur->copyTo(dst);
  return true;
}

}  // namespace smodp::sdk
