#include "smodp/models/checkpoint.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <string>

#include "smodp/models/config_json.h"
#include "smodp/models/tensors.h"
#include "smodp/models/text_encoder.h"

namespace smodp::models {
namespace {

std::string temp_path(const char* name) {
  return "/tmp/smodp_ckpt_test_" + std::to_string(getpid()) + "_" + name;
}

std::string error_of(const std::string& path, const ModelConfig* cfg = nullptr) {
  try {
    read_checkpoint(path, cfg);
  } catch (const SafeTensorsError& e) {
    return e.what();
  }
  return "";
}

TEST(Checkpoint, InitIsDeterministicAndRoundTrips) {
  const auto cfg = load_config("tiny");
  const auto a = init_checkpoint(cfg, 5), b = init_checkpoint(cfg, 5), c = init_checkpoint(cfg, 6);
  EXPECT_EQ(a.tensors, b.tensors);
  EXPECT_NE(a.tensors, c.tensors);
  const auto path = temp_path("rt.safetensors");
  write_checkpoint(a, path);
  const auto r = read_checkpoint(path);
  EXPECT_EQ(r.config, cfg);
  EXPECT_EQ(r.tensors, a.tensors);
  std::remove(path.c_str());
}

TEST(Checkpoint, InitFollowsTheDocumentedRule) {
  const auto cfg = load_config("tiny");
  const auto ck = init_checkpoint(cfg, 1);
  const auto& w = ck.at("layers.0.experts.0.fc1.weight");
  const float bound = 1.0f / std::sqrt(static_cast<float>(cfg.d_model));
  float mx = 0;
  for (float x : w) mx = std::max(mx, std::fabs(x));
  EXPECT_LE(mx, bound);
  EXPECT_GT(mx, 0.9f * bound);
  for (float x : ck.at("layers.0.norm1.weight")) EXPECT_EQ(x, 1.0f);
  for (float x : ck.at("norm.action_max")) EXPECT_EQ(x, 1.0f);
}

TEST(Checkpoint, RejectsNaNAndMentionsTheTensor) {
  const auto cfg = load_config("tiny");
  auto ck = init_checkpoint(cfg, 1);
  ck.at("head.out.weight")[3] = NAN;
  const auto path = temp_path("nan.safetensors");
  write_checkpoint(ck, path);
  const auto e = error_of(path);
  EXPECT_NE(e.find("head.out.weight"), std::string::npos) << e;
  EXPECT_NE(e.find("NaN"), std::string::npos) << e;
  std::remove(path.c_str());
}

TEST(Checkpoint, RejectsAConfigThatDoesNotMatch) {
  const auto tiny = load_config("tiny");
  const auto edge = load_config("edge");
  const auto path = temp_path("mismatch.safetensors");
  write_checkpoint(init_checkpoint(tiny, 1), path);
  EXPECT_NE(error_of(path, &edge).find("does not match"), std::string::npos);
  EXPECT_TRUE(error_of(path, &tiny).empty());
  std::remove(path.c_str());
}

TEST(Checkpoint, RejectsMissingAndExtraTensorsAgainstAGivenConfig) {
  const auto cfg = load_config("tiny");
  const auto ck = init_checkpoint(cfg, 1);
  SafeTensorsWriter w;  // no stored config: the given one decides the tensor list
  for (const auto& s : tensor_list(cfg)) {
    if (std::string(s.name) == "act.pos") continue;
    w.add_f32(s.name, std::vector<int64_t>(s.shape, s.shape + s.rank), ck.at(s.name).data());
  }
  const auto path = temp_path("missing.safetensors");
  w.write(path);
  EXPECT_NE(error_of(path, &cfg).find("act.pos"), std::string::npos);
  EXPECT_NE(error_of(path).find("--config"), std::string::npos);
  std::remove(path.c_str());
}

TEST(TextEncoder, DeterministicUnitVectorsWithLexicalSimilarity) {
  const auto a = lexical_embedding("pick up the red cup", 64);
  const auto b = lexical_embedding("Pick up the red cup", 64);
  const auto c = lexical_embedding("pick up the blue cup", 64);
  const auto d = lexical_embedding("open drawer", 64);
  EXPECT_EQ(a, b);
  auto dot = [](const std::vector<float>& x, const std::vector<float>& y) {
    double s = 0;
    for (size_t i = 0; i < x.size(); ++i) s += x[i] * y[i];
    return s;
  };
  EXPECT_NEAR(dot(a, a), 1.0, 1e-5);
  EXPECT_GT(dot(a, c), dot(a, d) + 0.3);
  EXPECT_EQ(lexical_embedding("", 8), std::vector<float>(8, 0.0f));
}

}  // namespace
}  // namespace smodp::models
