// init -> convert -> load: the file holds the checkpoint's values (f32 bit-exact, int8 within
// half a quantisation step), in the layout the loader requires, for every quantize mode.
#include "smodp/converter/convert.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstring>

#include "smodp/fb/smodp_model_generated.h"
#include "smodp/models/config_json.h"
#include "smodp/models/crc32c.h"
#include "smodp/models/tensors.h"
#include "smodp/runtime/model.h"

namespace smodp {
namespace {

using converter::ConvertOptions;
using converter::Quantize;

models::Checkpoint tiny_checkpoint() {
  return models::init_checkpoint(models::load_config("tiny"), 0);
}

void check_round_trip(const models::Checkpoint& ck, Quantize q) {
  ConvertOptions o;
  o.quantize = q;
  const auto res = converter::convert(ck, o);
  runtime::ModelView v;
  const auto st = runtime::load_model(res.data(), res.size(), &v);
  ASSERT_TRUE(st.ok()) << st.message;
  const auto specs = models::tensor_list(ck.config);
  ASSERT_EQ(v.tensor_count(), static_cast<int>(specs.size()));
  int n_int8 = 0;
  for (size_t i = 0; i < specs.size(); ++i) {
    const auto& s = specs[i];
    const auto t = v.tensor(static_cast<int>(i));
    const auto& w = ck.at(s.name);
    ASSERT_STREQ(t.name, s.name);
    ASSERT_EQ((t.data - res.data()) % 64, 0) << s.name << ": data not aligned to the file start";
    const bool want_int8 =
        s.is_linear() && (q == Quantize::kAll || (q == Quantize::kExperts && s.is_expert()));
    ASSERT_EQ(t.type == runtime::TensorType::kI8, want_int8) << s.name;
    if (!want_int8) {
      ASSERT_EQ(t.data_bytes, w.size() * 4);
      EXPECT_EQ(std::memcmp(t.data, w.data(), t.data_bytes), 0) << s.name << " not bit-equal";
      continue;
    }
    ++n_int8;
    const int64_t out = s.shape[0], in = s.shape[1];
    ASSERT_EQ(t.row_stride, static_cast<uint32_t>((in + 63) / 64 * 64));
    // Blocks of 16 channels: out rounded up to 16 channels of row_stride bytes.
    const int64_t channels = (out + 15) / 16 * 16;
    ASSERT_EQ(t.data_bytes, static_cast<size_t>(channels) * t.row_stride) << s.name;
    // Weight (o, j) of the interleaved layout, written out here rather than taken from
    // models/int8_layout.h so the test checks the documented layout itself.
    auto q = [&](int64_t o, int64_t j) {
      return t.i8()[o / 16 * 16 * t.row_stride + j / 4 * 64 + o % 16 * 4 + j % 4];
    };
    double max_err = 0.0;
    for (int64_t r = 0; r < channels; ++r) {
      if (r >= out) {
        for (uint32_t j = 0; j < t.row_stride; ++j) ASSERT_EQ(q(r, j), 0) << s.name;
        continue;
      }
      const float scale = t.scales[r];
      ASSERT_GT(scale, 0.0f);
      for (int64_t j = 0; j < in; ++j) {
        const double err = std::fabs(w[r * in + j] - static_cast<double>(scale) * q(r, j));
        max_err = std::max(max_err, err);
        // The acceptance bound: within half a quantisation step of the original.
        ASSERT_LE(err, 0.5 * scale * (1.0 + 1e-6)) << s.name << " row " << r << " col " << j;
      }
      for (uint32_t j = static_cast<uint32_t>(in); j < t.row_stride; ++j) ASSERT_EQ(q(r, j), 0);
    }
    EXPECT_NEAR(t.max_abs_error, max_err, 1e-7) << s.name;
    EXPECT_GT(t.rel_l2_error, 0.0f);
    EXPECT_LT(t.rel_l2_error, 0.01f) << s.name;
  }
  EXPECT_EQ(res.summary.tensors_quantized, n_int8);
  if (q == Quantize::kNone)
    EXPECT_EQ(res.summary.file_weight_bytes, res.summary.f32_bytes);
  else
    EXPECT_LT(res.summary.file_weight_bytes, res.summary.f32_bytes);
}

TEST(Convert, RoundTripNone) {
  check_round_trip(tiny_checkpoint(), Quantize::kNone);
}
TEST(Convert, RoundTripExperts) {
  check_round_trip(tiny_checkpoint(), Quantize::kExperts);
}
TEST(Convert, RoundTripAll) {
  check_round_trip(tiny_checkpoint(), Quantize::kAll);
}

// experts-int4: the experts' linear weights int4 within half a group step, everything else
// float32 bit for bit; nibbles and scales checked against the documented layout itself.
void check_int4_round_trip(const models::Checkpoint& ck) {
  ConvertOptions o;
  o.quantize = Quantize::kExpertsInt4;
  const auto res = converter::convert(ck, o);
  runtime::ModelView v;
  const auto st = runtime::load_model(res.data(), res.size(), &v);
  ASSERT_TRUE(st.ok()) << st.message;
  EXPECT_EQ(v.flatbuffer()->format_version(), 3u);
  EXPECT_EQ(v.flatbuffer()->provenance()->quantize()->str(), "experts-int4");
  const auto specs = models::tensor_list(ck.config);
  int n_int4 = 0;
  for (size_t i = 0; i < specs.size(); ++i) {
    const auto& s = specs[i];
    const auto t = v.tensor(static_cast<int>(i));
    const auto& w = ck.at(s.name);
    if (!(s.is_linear() && s.is_expert())) {
      ASSERT_EQ(t.type, runtime::TensorType::kF32) << s.name;
      EXPECT_EQ(std::memcmp(t.data, w.data(), t.data_bytes), 0) << s.name << " not bit-equal";
      continue;
    }
    ++n_int4;
    ASSERT_EQ(t.type, runtime::TensorType::kI4) << s.name;
    const int64_t out = s.shape[0], in = s.shape[1], groups = (in + 31) / 32;
    const int64_t channels = (out + 15) / 16 * 16;
    ASSERT_EQ(t.row_stride, static_cast<uint32_t>(16 * groups));
    ASSERT_EQ(t.data_bytes, static_cast<size_t>(channels) * t.row_stride);
    auto q = [&](int64_t o, int64_t j) {
      const uint8_t b = t.data[o / 16 * 16 * t.row_stride + j / 8 * 64 + o % 16 * 4 + j % 4];
      const int nib = (j / 4) % 2 ? b >> 4 : b & 15;
      return nib >= 8 ? nib - 16 : nib;
    };
    auto scale = [&](int64_t o, int64_t g) {
      return t.scales[o / 16 * 16 * groups + g * 16 + o % 16];
    };
    double max_err = 0.0;
    for (int64_t r = 0; r < channels; ++r)
      for (int64_t j = 0; j < 32 * groups; ++j) {
        if (r >= out || j >= in) {
          ASSERT_EQ(q(r, j), 0) << s.name << " padding " << r << " " << j;
          if (r >= out) {
            ASSERT_EQ(scale(r, j / 32), 0.0f);
          }
          continue;
        }
        const float sc = scale(r, j / 32);
        ASSERT_GT(sc, 0.0f);
        ASSERT_GE(q(r, j), -7);
        const double err = std::fabs(w[r * in + j] - static_cast<double>(sc) * q(r, j));
        max_err = std::max(max_err, err);
        ASSERT_LE(err, 0.5 * sc * (1.0 + 1e-6)) << s.name << " row " << r << " col " << j;
      }
    EXPECT_NEAR(t.max_abs_error, max_err, 1e-7) << s.name;
    // Uniform-like weights: about 1/sqrt(12) of a step of max/7 against an rms of max/sqrt(3).
    EXPECT_GT(t.rel_l2_error, 0.02f) << s.name;
    EXPECT_LT(t.rel_l2_error, 0.15f) << s.name;
  }
  EXPECT_EQ(res.summary.tensors_quantized, n_int4);
  EXPECT_EQ(res.summary.tensors_int4, n_int4);
  EXPECT_EQ(v.flatbuffer()->quant()->tensors_int4(), n_int4);
  // The experts' bytes: about half of int8's plus a scale per 32 weights.
  ConvertOptions o8;
  const auto int8 = converter::convert(ck, o8);
  EXPECT_LT(res.summary.file_weight_bytes, int8.summary.file_weight_bytes);
}

TEST(Convert, RoundTripExpertsInt4) {
  check_int4_round_trip(tiny_checkpoint());
  // Inputs that are not a multiple of 32 and outputs that are not a multiple of 16.
  auto cfg = models::load_config("tiny");
  cfg.expert_hidden = 40;
  check_int4_round_trip(models::init_checkpoint(cfg, 5));
}

TEST(Convert, FilesWithoutInt4KeepFormatVersion2) {
  // Version-2 runtimes read every file that has no int4 tensor: the converter writes 2 then.
  for (Quantize q : {Quantize::kNone, Quantize::kExperts, Quantize::kAll}) {
    ConvertOptions o;
    o.quantize = q;
    const auto res = converter::convert(tiny_checkpoint(), o);
    runtime::ModelView v;
    ASSERT_TRUE(runtime::load_model(res.data(), res.size(), &v).ok());
    EXPECT_EQ(v.flatbuffer()->format_version(), 2u) << converter::to_string(q);
    // The summary carries no int4 count at all, as before version 3.
    EXPECT_FALSE(
        flatbuffers::IsFieldPresent(v.flatbuffer()->quant(), fb::QuantSummary::VT_TENSORS_INT4));
  }
}

TEST(Convert, DenseAndOtherConfigsRoundTrip) {
  auto cfg = models::load_config("tiny");
  cfg.routing = models::RoutingMode::kDense;
  check_round_trip(models::init_checkpoint(cfg, 3), Quantize::kAll);
  auto cfg2 = models::load_config("tiny");
  cfg2.n_frames = 2;
  cfg2.tokens_per_view = 1;
  check_round_trip(models::init_checkpoint(cfg2, 4), Quantize::kExperts);
}

TEST(Convert, ZeroRowsQuantiseToScaleOne) {
  auto ck = tiny_checkpoint();
  auto& w = ck.at("layers.0.experts.0.fc1.weight");
  std::fill(w.begin(), w.begin() + 64, 0.0f);  // row 0 of [128, 64]
  check_round_trip(ck, Quantize::kExperts);
  const auto res = converter::convert(ck, {});
  runtime::ModelView v;
  ASSERT_TRUE(runtime::load_model(res.data(), res.size(), &v).ok());
  const auto t = v.tensor(v.find_tensor("layers.0.experts.0.fc1.weight"));
  EXPECT_EQ(t.scales[0], 1.0f);
  // Channel 0's bytes: the first 4 of every 64-byte group of its block.
  for (int j = 0; j < 64; ++j) EXPECT_EQ(t.i8()[j / 4 * 64 + j % 4], 0);
}

TEST(Convert, ChecksumsProvenanceAndDeterminism) {
  const auto ck = tiny_checkpoint();
  ConvertOptions o;
  o.created_utc = "2000-01-01T00:00:00Z";
  o.source_sha256 = std::string(64, 'a');
  o.source_name = "tiny.safetensors";
  const auto a = converter::convert(ck, o);
  const auto b = converter::convert(ck, o);
  ASSERT_EQ(a.size(), b.size());
  EXPECT_EQ(std::memcmp(a.data(), b.data(), a.size()), 0) << "same input, different bytes";
  EXPECT_EQ(a.size() % 64, 0u);
  const fb::Model* m = fb::GetModel(a.data());
  EXPECT_EQ(m->file_crc(), a.file_crc);
  EXPECT_EQ(m->provenance()->tool()->str(), "smodp convert");
  EXPECT_EQ(m->provenance()->tool_version()->str(), SMODP_TOOL_VERSION_FOR_TESTS);
  EXPECT_EQ(m->provenance()->source_name()->str(), "tiny.safetensors");
  EXPECT_EQ(m->provenance()->quantize()->str(), "experts");
  for (const fb::Tensor* t : *m->tensors())
    EXPECT_EQ(t->data_crc(), models::crc32c(0, t->data()->data(), t->data()->size()));
  // Default timestamp: now, in UTC ISO 8601.
  const auto now = converter::convert(ck, {});
  const std::string ts = fb::GetModel(now.data())->provenance()->created_utc()->str();
  ASSERT_EQ(ts.size(), 20u) << ts;
  EXPECT_EQ(ts.back(), 'Z');
}

TEST(Convert, PaperScaleSizeIsAboutAQuarterOfFloat) {
  // Sizes only (no weights): int8 experts shrink the paper model's weights to 0.32x (the
  // experts are 94% of its parameters; the rest stays float32).
  const auto cfg = models::load_config("paper");
  uint64_t f32 = 0, int8 = 0;
  for (const auto& s : models::tensor_list(cfg)) {
    f32 += 4 * static_cast<uint64_t>(s.numel());
    int8 += s.is_expert() && s.is_linear()
                ? static_cast<uint64_t>(s.shape[0]) * ((s.shape[1] + 63) / 64 * 64) + 4 * s.shape[0]
                : 4 * static_cast<uint64_t>(s.numel());
  }
  EXPECT_GT(f32, 1500ull << 20);
  EXPECT_LT(static_cast<double>(int8) / f32, 0.33);
}

TEST(Convert, RejectsBadTablesAndWrongSizes) {
  auto ck = tiny_checkpoint();
  ConvertOptions o;
  o.tasks.push_back({"t", "do it", std::vector<float>(5, 0.0f)});
  EXPECT_THROW(converter::convert(ck, o), converter::ConvertError);
  o.tasks.clear();
  o.skills.push_back({"s", std::vector<float>(32, 1.0f)});  // not unit length
  EXPECT_THROW(converter::convert(ck, o), converter::ConvertError);
  ck.at("head.out.weight").pop_back();
  try {
    converter::convert(ck, {});
    FAIL() << "a short tensor was accepted";
  } catch (const converter::ConvertError& e) {
    EXPECT_NE(std::string(e.what()).find("head.out.weight"), std::string::npos) << e.what();
  }
}

TEST(Checkpoints, ConfigMismatchAndNanWeightsAreRejectedOnRead) {
  const std::string dir = ::testing::TempDir();
  auto ck = tiny_checkpoint();
  models::write_checkpoint(ck, dir + "/good.safetensors");
  auto other = models::load_config("tiny");
  other.d_model = 128;
  EXPECT_THROW(models::read_checkpoint(dir + "/good.safetensors", &other),
               models::SafeTensorsError);
  const auto same = models::load_config("tiny");
  EXPECT_NO_THROW(models::read_checkpoint(dir + "/good.safetensors", &same));
  ck.at("layers.1.experts.3.fc2.weight")[17] = std::nanf("");
  models::write_checkpoint(ck, dir + "/nan.safetensors");
  try {
    models::read_checkpoint(dir + "/nan.safetensors");
    FAIL() << "NaN accepted";
  } catch (const models::SafeTensorsError& e) {
    EXPECT_NE(std::string(e.what()).find("layers.1.experts.3.fc2.weight"), std::string::npos);
  }
}

}  // namespace
}  // namespace smodp
