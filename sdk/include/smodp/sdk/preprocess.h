// Camera frames -> the model's input: any size and encoding (rgb8, bgr8, mono8, rgba8,
// bgra8) is cropped to a square (or stretched), resized with area averaging, optionally
// flipped vertically (OpenGL cameras deliver the bottom row first) and converted to RGB uint8
// of image_size x image_size. A frame that does not describe itself consistently is rejected
// with a reason, never read out of bounds.
#pragma once

#include <cstddef>
#include <cstdint>
#include <memory>
#include <string>

namespace smodp::sdk {

enum class CropMode {
  kCenter,   // the largest centred square, then resize (keeps the aspect ratio)
  kStretch,  // resize the whole frame to a square (what a model trained on squashed frames saw)
};

bool parse_crop_mode(const std::string& s, CropMode* out);
const char* to_string(CropMode m);

struct CameraOptions {
  int image_size = 64;  // the model's square input
  CropMode crop = CropMode::kCenter;
  bool flip_vertical = false;
};

// One incoming frame as sensor_msgs/Image describes it.
struct FrameView {
  const uint8_t* data = nullptr;
  size_t size = 0;  // bytes available at data
  int width = 0;
  int height = 0;
  int step = 0;  // bytes per row
  const char* encoding = "";
};

inline constexpr int kMaxFrameSide = 8192;

// Reusable per-camera scratch buffers: after the first frame of a given size, run() does
// not allocate.
class Preprocessor {
 public:
  explicit Preprocessor(const CameraOptions& opts);
  ~Preprocessor();
  Preprocessor(const Preprocessor&) = delete;
  Preprocessor& operator=(const Preprocessor&) = delete;

  // Writes image_size * image_size * 3 bytes of RGB to `out`. On a malformed frame returns
  // false with the reason in `reason` and leaves `out` untouched.
  bool run(const FrameView& in, uint8_t* out, std::string* reason);

  const CameraOptions& options() const { return opts_; }

 private:
  struct Scratch;
  CameraOptions opts_;
  std::unique_ptr<Scratch> s_;
};

// Checks a frame's self-description (sizes, encoding, step, byte count); "" if valid.
std::string check_frame(const FrameView& in);

}  // namespace smodp::sdk
