#include "smodp/models/safetensors.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <string>

namespace smodp::models {
namespace {

std::vector<uint8_t> raw(const std::string& header, size_t data_bytes) {
  std::vector<uint8_t> b(8 + header.size() + data_bytes, 0);
  const uint64_t n = header.size();
  for (int i = 0; i < 8; ++i) b[i] = static_cast<uint8_t>(n >> (8 * i));
  std::memcpy(b.data() + 8, header.data(), header.size());
  return b;
}

std::string error_of(std::vector<uint8_t> b) {
  try {
    SafeTensorsFile::parse(std::move(b), "t.safetensors");
  } catch (const SafeTensorsError& e) {
    return e.what();
  }
  return "";
}

TEST(SafeTensors, RoundTripEveryDtype) {
  SafeTensorsWriter w;
  const float f[6] = {1.5f, -2.0f, 0.0f, 3.25f, 1e-3f, -7.0f};
  w.add_f32("a", {2, 3}, f);
  const uint16_t h[2] = {f32_to_f16(1.5f), f32_to_f16(-0.333f)};
  w.add("b", DType::kF16, {2}, h, 4);
  const uint16_t bf[2] = {f32_to_bf16(2.0f), f32_to_bf16(-1.25f)};
  w.add("c", DType::kBF16, {2}, bf, 4);
  const int8_t q[3] = {-127, 0, 127};
  w.add("d", DType::kI8, {3}, q, 3);
  w.set_metadata("k", "v");
  auto f2 = SafeTensorsFile::parse(w.serialize());
  EXPECT_EQ(f2.to_f32("a"), std::vector<float>(f, f + 6));
  EXPECT_FLOAT_EQ(f2.to_f32("b")[0], 1.5f);
  EXPECT_NEAR(f2.to_f32("b")[1], -0.333f, 1e-3);
  EXPECT_FLOAT_EQ(f2.to_f32("c")[1], -1.25f);
  EXPECT_EQ(f2.to_f32("d"), (std::vector<float>{-127, 0, 127}));
  EXPECT_EQ(f2.metadata().at("k"), "v");
  EXPECT_EQ(f2.find("a")->shape, (std::vector<int64_t>{2, 3}));
}

TEST(SafeTensors, HalfConversionsRoundTrip) {
  for (float v : {0.0f, 1.0f, -2.5f, 65504.0f, 6.1e-5f, 3e-7f})
    EXPECT_NEAR(f16_to_f32(f32_to_f16(v)), v, std::fabs(v) * 1e-3 + 1e-7) << v;
  EXPECT_TRUE(std::isinf(f16_to_f32(f32_to_f16(1e6f))));
}

TEST(SafeTensors, RejectsTruncation) {
  SafeTensorsWriter w;
  const float f[4] = {1, 2, 3, 4};
  w.add_f32("a", {4}, f);
  const auto good = w.serialize();
  for (size_t n = 0; n < good.size(); ++n) {
    std::vector<uint8_t> cut(good.begin(), good.begin() + static_cast<long>(n));
    EXPECT_FALSE(error_of(cut).empty()) << "length " << n;
  }
}

TEST(SafeTensors, RejectsBadHeaders) {
  EXPECT_NE(error_of(raw("{", 0)).find("JSON"), std::string::npos);
  EXPECT_NE(
      error_of(raw(R"({"a":{"dtype":"F64","shape":[1],"data_offsets":[0,8]}})", 8)).find("dtype"),
      std::string::npos);
  EXPECT_NE(
      error_of(raw(R"({"a":{"dtype":"F32","shape":[2],"data_offsets":[0,4]}})", 4)).find("need"),
      std::string::npos);
  EXPECT_NE(error_of(raw(R"({"a":{"dtype":"F32","shape":[1],"data_offsets":[0,4]},
                             "b":{"dtype":"F32","shape":[1],"data_offsets":[2,6]}})",
                         8))
                .find("overlap"),
            std::string::npos);
  EXPECT_NE(error_of(raw(R"({"a":{"dtype":"F32","shape":[1],"data_offsets":[0,4]},
                             "a":{"dtype":"F32","shape":[1],"data_offsets":[4,8]}})",
                         8))
                .find("twice"),
            std::string::npos);
  EXPECT_NE(error_of(raw(R"({"a":{"dtype":"F32","shape":[1],"data_offsets":[4,8]}})", 4))
                .find("truncated"),
            std::string::npos);
  EXPECT_NE(error_of(raw(R"({"a":{"dtype":"F32","shape":[-1],"data_offsets":[0,4]}})", 4))
                .find("negative"),
            std::string::npos);
  EXPECT_NE(
      error_of(raw(R"({"a":{"dtype":"F32","shape":[1],"data_offsets":[4,0]}})", 4)).find("order"),
      std::string::npos);
  auto huge = raw("{}", 0);
  huge[7] = 0x7f;
  EXPECT_FALSE(error_of(huge).empty());
}

TEST(SafeTensors, WriterRejectsDuplicatesAndWrongSizes) {
  SafeTensorsWriter w;
  const float f[2] = {1, 2};
  w.add_f32("a", {2}, f);
  EXPECT_THROW(w.add_f32("a", {2}, f), SafeTensorsError);
  EXPECT_THROW(w.add("b", DType::kF32, {3}, f, 8), SafeTensorsError);
}

}  // namespace
}  // namespace smodp::models
