#include <gtest/gtest.h>

#include <cstring>
#include <string>
#include <vector>

#include "smodp/converter/convert.h"

namespace smodp {
namespace {

TEST(Quantize, ScaleIsRowMaxOver127AndRowsArePadded) {
  const float w[2 * 3] = {1.0f, -0.5f, 0.25f, 0.0f, 0.0f, 0.0f};
  const auto q = converter::quantize_rows(w, 2, 3);
  EXPECT_EQ(q.row_stride, 64u);
  ASSERT_EQ(q.q.size(), 128u);
  EXPECT_FLOAT_EQ(q.scales[0], 1.0f / 127.0f);
  EXPECT_EQ(q.q[0], 127);
  EXPECT_EQ(q.q[1], -64);  // -63.5 rounds half to even
  EXPECT_EQ(q.q[2], 32);   // 31.75
  for (size_t j = 3; j < 64; ++j) EXPECT_EQ(q.q[j], 0);
  EXPECT_EQ(q.scales[1], 1.0f);  // an all-zero row
  for (size_t j = 64; j < 128; ++j) EXPECT_EQ(q.q[j], 0);
}

TEST(Quantize, RoundsHalfToEvenAndNeverEmitsMinus128) {
  // scale = 127/127 = 1: values land exactly on .5 boundaries.
  const float w[6] = {127.0f, 0.5f, 1.5f, 2.5f, -2.5f, -127.0f};
  const auto q = converter::quantize_rows(w, 1, 6);
  EXPECT_FLOAT_EQ(q.scales[0], 1.0f);
  EXPECT_EQ(q.q[1], 0);
  EXPECT_EQ(q.q[2], 2);
  EXPECT_EQ(q.q[3], 2);
  EXPECT_EQ(q.q[4], -2);
  EXPECT_EQ(q.q[5], -127);
  EXPECT_FLOAT_EQ(q.max_abs_error, 0.5f);
}

TEST(Quantize, StrideRoundsUpToSixtyFour) {
  std::vector<float> w(3 * 130, 0.1f);
  const auto q = converter::quantize_rows(w.data(), 3, 130);
  EXPECT_EQ(q.row_stride, 192u);
  EXPECT_EQ(q.q.size(), 3u * 192u);
  EXPECT_NEAR(q.rel_l2_error, 0.0f, 1e-6f);  // every value is the row max: exact
}

TEST(Quantize, Int4ScalesPerGroupOf32RoundHalfEvenAndStayInPlusMinus7) {
  // 70 inputs: groups [0, 32), [32, 64) and [64, 70).
  std::vector<float> w(70, 0.0f);
  w[0] = 7.0f, w[1] = 0.5f, w[2] = 1.5f, w[3] = -2.5f, w[4] = -7.0f;  // scale 1
  w[40] = -14.0f, w[41] = 3.0f;                                       // scale 2
  w[69] = 0.25f;                                                      // scale 0.25 / 7
  std::vector<int8_t> q(70, 99);
  std::vector<float> scales(3);
  double err_sq = 0, ref_sq = 0, max_abs = 0;
  converter::quantize_row_i4(w.data(), 70, q.data(), scales.data(), &err_sq, &ref_sq, &max_abs);
  EXPECT_EQ(scales[0], 1.0f);
  EXPECT_EQ(scales[1], 2.0f);
  EXPECT_FLOAT_EQ(scales[2], 0.25f / 7.0f);
  EXPECT_EQ(q[0], 7);
  EXPECT_EQ(q[1], 0);   // 0.5 -> 0
  EXPECT_EQ(q[2], 2);   // 1.5 -> 2
  EXPECT_EQ(q[3], -2);  // -2.5 -> -2
  EXPECT_EQ(q[4], -7);
  EXPECT_EQ(q[40], -7);
  EXPECT_EQ(q[41], 2);  // 1.5 -> 2
  EXPECT_EQ(q[69], 7);
  for (int8_t v : q) EXPECT_GE(v, -7);
  EXPECT_DOUBLE_EQ(max_abs, 1.0);  // w[41]: 3 - 2 * 2
  EXPECT_GT(ref_sq, 0.0);
  // An all-zero group keeps scale 1, as an all-zero int8 row does.
  std::vector<float> z(32, 0.0f);
  float zs = 0.0f;
  converter::quantize_row_i4(z.data(), 32, q.data(), &zs, &err_sq, &ref_sq, &max_abs);
  EXPECT_EQ(zs, 1.0f);
}

TEST(Sha256, KnownVectors) {
  EXPECT_EQ(converter::sha256_hex("", 0),
            "e3b0c44298fc1c149afbf4c8996fb92427ae41e4649b934ca495991b7852b855");
  EXPECT_EQ(converter::sha256_hex("abc", 3),
            "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad");
  const std::string two = "abcdbcdecdefdefgefghfghighijhijkijkljklmklmnlmnomnopnopq";
  EXPECT_EQ(converter::sha256_hex(two.data(), two.size()),
            "248d6a61d20638b8e5c026930c3e6039a33ce45964ff2167f6ecedd419db06c1");
  const std::string million(1000000, 'a');
  EXPECT_EQ(converter::sha256_hex(million.data(), million.size()),
            "cdc76e5c9914fb9281a1c7e284d73e67f1809a48a497200e046d39ccc7112cd0");
  // Lengths around the padding boundary (55, 56, 63, 64 bytes); 56 checked with Python hashlib.
  std::string prev;
  for (size_t n : {55u, 56u, 63u, 64u}) {
    const std::string s(n, 'x');
    const auto h = converter::sha256_hex(s.data(), s.size());
    EXPECT_NE(h, prev);
    prev = h;
  }
  const std::string s56(56, 'x');
  EXPECT_EQ(converter::sha256_hex(s56.data(), 56),
            "04c26261370ee7541549d16dee320c723e3fd14671e66a099afe0a377c16888e");
}

}  // namespace
}  // namespace smodp
