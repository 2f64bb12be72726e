// Frames to data-URL payloads: OpenCV encodes, base64 wraps.
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "internal.h"
#include "smodp/annotate/annotate.h"

namespace smodp::annotate::detail {

std::string base64_encode(const uint8_t* data, size_t n) {
  static const char kAlphabet[] =
      "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
  std::string out;
  out.reserve((n + 2) / 3 * 4);
  size_t i = 0;
  for (; i + 3 <= n; i += 3) {
    const uint32_t v = (uint32_t{data[i]} << 16) | (uint32_t{data[i + 1]} << 8) | data[i + 2];
    out.push_back(kAlphabet[(v >> 18) & 63]);
    out.push_back(kAlphabet[(v >> 12) & 63]);
    out.push_back(kAlphabet[(v >> 6) & 63]);
    out.push_back(kAlphabet[v & 63]);
  }
  if (i < n) {
    uint32_t v = uint32_t{data[i]} << 16;
    if (i + 1 < n) v |= uint32_t{data[i + 1]} << 8;
    out.push_back(kAlphabet[(v >> 18) & 63]);
    out.push_back(kAlphabet[(v >> 12) & 63]);
    out.push_back(i + 1 < n ? kAlphabet[(v >> 6) & 63] : '=');
    out.push_back('=');
  }
  return out;
}

std::vector<uint8_t> encode_frame(const uint8_t* rgb, int size, const std::string& format,
                                  int jpeg_quality, bool rotate180) {
  const cv::Mat in(size, size, CV_8UC3, const_cast<uint8_t*>(rgb));
  cv::Mat bgr;
  cv::cvtColor(in, bgr, cv::COLOR_RGB2BGR);  // imencode expects OpenCV's BGR order
  if (rotate180) cv::flip(bgr, bgr, -1);
  std::vector<uint8_t> out;
  bool ok = false;
  if (format == "jpeg")
    ok = cv::imencode(".jpg", bgr, out, {cv::IMWRITE_JPEG_QUALITY, jpeg_quality});
  else if (format == "png")
    ok = cv::imencode(".png", bgr, out);
  else
    throw AnnotateError("image format must be jpeg or png, not '" + format + "'");
  if (!ok) throw AnnotateError("OpenCV could not encode a frame as " + format);
  return out;
}

}  // namespace smodp::annotate::detail
