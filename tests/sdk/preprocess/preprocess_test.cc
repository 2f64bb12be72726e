#include "smodp/sdk/preprocess.h"

#include <gtest/gtest.h>

#include <cstring>
#include <opencv2/imgproc.hpp>
#include <vector>

namespace smodp::sdk {
namespace {

FrameView view(const std::vector<uint8_t>& d, int w, int h, int step, const char* enc) {
  FrameView f;
  f.data = d.data();
  f.size = d.size();
  f.width = w;
  f.height = h;
  f.step = step;
  f.encoding = enc;
  return f;
}

// A frame whose pixel (x, y) is (x, y, 7) in RGB, with `pad` bytes after every row.
std::vector<uint8_t> ramp(int w, int h, int pad) {
  std::vector<uint8_t> d(static_cast<size_t>(w * 3 + pad) * h, 0xEE);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      uint8_t* p = &d[static_cast<size_t>(y) * (w * 3 + pad) + x * 3];
      p[0] = static_cast<uint8_t>(x);
      p[1] = static_cast<uint8_t>(y);
      p[2] = 7;
    }
  return d;
}

TEST(Preprocess, SameSizeRgbIsCopiedExactlyEvenWithRowPadding) {
  Preprocessor pre({4, CropMode::kCenter, false});
  const auto d = ramp(4, 4, 5);
  std::vector<uint8_t> out(4 * 4 * 3);
  std::string why;
  ASSERT_TRUE(pre.run(view(d, 4, 4, 4 * 3 + 5, "rgb8"), out.data(), &why)) << why;
  for (int y = 0; y < 4; ++y)
    for (int x = 0; x < 4; ++x) {
      EXPECT_EQ(out[(y * 4 + x) * 3 + 0], x);
      EXPECT_EQ(out[(y * 4 + x) * 3 + 1], y);
      EXPECT_EQ(out[(y * 4 + x) * 3 + 2], 7);
    }
}

TEST(Preprocess, BgrAndMonoBecomeRgb) {
  Preprocessor pre({2, CropMode::kCenter, false});
  std::vector<uint8_t> bgr = {1, 2, 3, 1, 2, 3, 1, 2, 3, 1, 2, 3};
  std::vector<uint8_t> out(12);
  std::string why;
  ASSERT_TRUE(pre.run(view(bgr, 2, 2, 6, "bgr8"), out.data(), &why)) << why;
  for (int i = 0; i < 4; ++i) {
    EXPECT_EQ(out[i * 3 + 0], 3);
    EXPECT_EQ(out[i * 3 + 2], 1);
  }
  std::vector<uint8_t> mono = {9, 9, 9, 9};
  ASSERT_TRUE(pre.run(view(mono, 2, 2, 2, "mono8"), out.data(), &why)) << why;
  for (uint8_t v : out) EXPECT_EQ(v, 9);
}

TEST(Preprocess, CenterCropKeepsTheMiddleSquareAndAreaAverages) {
  // 8 x 4 frame: left quarter 0, middle half 100/200 columns, right quarter 0.
  std::vector<uint8_t> d(8 * 4 * 3, 0);
  for (int y = 0; y < 4; ++y)
    for (int x = 2; x < 6; ++x)
      for (int c = 0; c < 3; ++c) d[(y * 8 + x) * 3 + c] = x < 4 ? 100 : 200;
  Preprocessor pre({2, CropMode::kCenter, false});
  std::vector<uint8_t> out(2 * 2 * 3);
  std::string why;
  ASSERT_TRUE(pre.run(view(d, 8, 4, 24, "rgb8"), out.data(), &why)) << why;
  // The crop is columns 2..5; area averaging 2x2 blocks gives 100 left, 200 right.
  EXPECT_EQ(out[0], 100);
  EXPECT_EQ(out[3], 200);
  EXPECT_EQ(out[6], 100);
  EXPECT_EQ(out[9], 200);
  // Stretch keeps the black borders in the average instead.
  Preprocessor st({2, CropMode::kStretch, false});
  ASSERT_TRUE(st.run(view(d, 8, 4, 24, "rgb8"), out.data(), &why)) << why;
  EXPECT_EQ(out[0], 50);
  EXPECT_EQ(out[3], 100);
}

TEST(Preprocess, FlipVerticalPutsTheBottomRowFirst) {
  Preprocessor pre({4, CropMode::kCenter, true});
  const auto d = ramp(4, 4, 0);
  std::vector<uint8_t> out(48);
  std::string why;
  ASSERT_TRUE(pre.run(view(d, 4, 4, 12, "rgb8"), out.data(), &why)) << why;
  EXPECT_EQ(out[1], 3);                // row 0 of the output is input row 3
  EXPECT_EQ(out[(3 * 4) * 3 + 1], 0);  // and the last row is input row 0
}

TEST(Preprocess, MatchesOpenCvAreaResizeOfALargeFrame) {
  cv::Mat src(480, 640, CV_8UC3);
  cv::randu(src, 0, 255);
  cv::Mat crop = src(cv::Rect(80, 0, 480, 480)), ref;
  cv::resize(crop, ref, cv::Size(64, 64), 0, 0, cv::INTER_AREA);
  std::vector<uint8_t> d(src.data, src.data + src.total() * 3);
  Preprocessor pre({64, CropMode::kCenter, false});
  std::vector<uint8_t> out(64 * 64 * 3);
  std::string why;
  ASSERT_TRUE(pre.run(view(d, 640, 480, 640 * 3, "rgb8"), out.data(), &why)) << why;
  EXPECT_EQ(0, std::memcmp(out.data(), ref.data, out.size()));
}

TEST(Preprocess, RejectsInconsistentFramesWithAReasonAndLeavesOutputAlone) {
  Preprocessor pre({4, CropMode::kCenter, false});
  std::vector<uint8_t> out(48, 0x5A);
  std::string why;
  const auto d = ramp(4, 4, 0);
  EXPECT_FALSE(pre.run(view(d, 4, 4, 12, "yuv422"), out.data(), &why));
  EXPECT_NE(why.find("encoding"), std::string::npos) << why;
  EXPECT_FALSE(pre.run(view(d, 4, 4, 11, "rgb8"), out.data(), &why));  // step < width * 3
  EXPECT_NE(why.find("step"), std::string::npos) << why;
  EXPECT_FALSE(pre.run(view(d, 4, 5, 12, "rgb8"), out.data(), &why));  // too few bytes
  EXPECT_NE(why.find("bytes"), std::string::npos) << why;
  EXPECT_FALSE(pre.run(view(d, 0, 4, 12, "rgb8"), out.data(), &why));
  EXPECT_FALSE(pre.run(view(d, 4, 4, 4, "mono8"), out.data(), &why));  // 48 bytes != 4 * 4
  for (uint8_t v : out) EXPECT_EQ(v, 0x5A);
}

}  // namespace
}  // namespace smodp::sdk
