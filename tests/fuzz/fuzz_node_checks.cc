// libFuzzer target: the node's checks of what arrives over DDS, on the code the node runs.
// The first byte picks the message:
//   0: sensor_msgs/Image: width, height, step and encoding from the input, the rest as data;
//      a frame the check accepts must preprocess (crop, resize, convert) within its bytes;
//   1: sensor_msgs/JointState: names and positions (by name and by count);
//   2: a task or instruction text: the rejection reason and the lexical embedding.
// Every reason must respect the node's text bounds.
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <string>
#include <vector>

#include "smodp/dds/checks.h"
#include "smodp/models/text_encoder.h"
#include "smodp/sdk/preprocess.h"

namespace {

struct Reader {
  const uint8_t* p;
  size_t n;
  uint32_t u32() {
    uint32_t v = 0;
    const size_t k = n < 4 ? n : 4;
    std::memcpy(&v, p, k);
    p += k;
    n -= k;
    return v;
  }
  std::string text(size_t max) {
    size_t k = n ? p[0] % (max + 1) : 0;
    if (n) ++p, --n;
    k = k < n ? k : n;
    std::string s(reinterpret_cast<const char*>(p), k);
    p += k;
    n -= k;
    return s;
  }
};

void check_bounded(const std::string& why, size_t max) {
  if (why.size() > max) __builtin_trap();
}

void image(Reader r) {
  smodp::sdk::FrameView fv;
  // Small sides mostly (fast), but the full 32-bit range reaches the size checks.
  const uint32_t w = r.u32(), h = r.u32(), step = r.u32();
  fv.width = static_cast<int>(w & 0x8000 ? w : w % 64);
  fv.height = static_cast<int>(h & 0x8000 ? h : h % 64);
  fv.step = static_cast<int>(step & 0x8000 ? step : step % 300);
  static const char* kEnc[] = {"rgb8", "bgr8", "mono8", "rgba8", "bgra8", "yuv422", ""};
  const std::string enc_text = r.text(16);
  const char* enc = kEnc[(r.n ? r.p[0] : 0) % 7];
  if (!enc_text.empty() && enc_text[0] == '!') enc = enc_text.c_str();  // any text at all
  fv.encoding = enc;
  std::vector<uint8_t> bytes(r.p, r.p + r.n);  // exactly the message's bytes, for ASan
  fv.data = bytes.empty() ? nullptr : bytes.data();
  fv.size = bytes.size();
  const std::string why = smodp::sdk::check_frame(fv);
  for (int size : {8, 17}) {
    smodp::sdk::Preprocessor pre(
        smodp::sdk::CameraOptions{size, smodp::sdk::CropMode::kCenter, size == 17});
    std::vector<uint8_t> out(static_cast<size_t>(size) * size * 3);
    std::string reason;
    if (pre.run(fv, out.data(), &reason) != why.empty()) __builtin_trap();
  }
  check_bounded(smodp::dds::bounded_text("camera agentview: " + why), smodp::dds::kMaxTextBytes);
}

void joint_state(Reader r) {
  const int proprio_dim = r.n ? r.p[0] % 12 : 0;
  const uint32_t n_pos = r.u32() % 16, n_names = r.u32() % 16;
  std::vector<std::string> names;
  std::vector<const char*> name_ptrs;
  for (uint32_t i = 0; i < n_names; ++i) names.push_back(r.text(6));
  for (uint32_t i = 0; i < n_names; ++i)
    name_ptrs.push_back(!names[i].empty() && names[i][0] == '0' ? nullptr : names[i].c_str());
  std::vector<double> pos(n_pos);
  for (auto& v : pos) {
    uint64_t bits = static_cast<uint64_t>(r.u32()) << 32 | r.u32();
    std::memcpy(&v, &bits, sizeof(v));
  }
  std::vector<std::string> wanted;
  if (r.n && r.p[0] & 1)
    for (int i = 0; i < proprio_dim; ++i) wanted.push_back(r.text(6));
  std::vector<float> out(proprio_dim);
  const std::string why = smodp::dds::check_joint_state(name_ptrs.data(), n_names, pos.data(),
                                                        n_pos, wanted, proprio_dim, out.data());
  if (why.empty())
    for (float v : out)
      if (!std::isfinite(v)) __builtin_trap();  // the policy gets finite floats only
  check_bounded(why, smodp::dds::kMaxTextBytes);
}

void task(Reader r) {
  const std::string text(reinterpret_cast<const char*>(r.p), r.n);
  check_bounded(smodp::dds::describe_unknown_task(text, 40), smodp::dds::kMaxQuotedBytes + 80);
  const std::string shown = smodp::dds::bounded_text(text);
  check_bounded(shown, smodp::dds::kMaxTextBytes);
  for (unsigned char c : shown)
    if (c < 0x20 || c == 0x7f) __builtin_trap();
  const std::vector<float> e = smodp::models::lexical_embedding(text, 32);
  if (e.size() != 32) __builtin_trap();
  for (float v : e)
    if (!std::isfinite(v)) __builtin_trap();
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  if (size < 1) return 0;
  Reader r{data + 1, size - 1};
  switch (data[0] % 3) {
    case 0:
      image(r);
      break;
    case 1:
      joint_state(r);
      break;
    default:
      task(r);
  }
  return 0;
}
