// smodp_trainer_parity end to end: the files it writes hold the library's loss terms and
// gradients, under the tensor-list names.
#include <gtest/gtest.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>

#include "smodp/models/checkpoint.h"
#include "smodp/models/config_json.h"
#include "smodp/models/safetensors.h"
#include "smodp/models/tensors.h"
#include "smodp/trainer/model.h"

namespace smodp::trainer {
namespace {

TEST(ParityTool, WritesLossesAndEveryGradient) {
  const models::ModelConfig cfg = models::load_config("tiny");
  const models::Checkpoint ck = models::init_checkpoint(cfg, 4);
  const auto dir = std::filesystem::temp_directory_path() / "smodp_parity_tool_test";
  std::filesystem::create_directories(dir);
  models::write_checkpoint(ck, (dir / "p.safetensors").string());

  const int B = 3, M = cfg.n_views * cfg.n_frames, S = cfg.image_size, U = cfg.text_dim;
  const int HA = cfg.horizon * cfg.action_dim;
  Batch b;
  b.size = B;
  for (int i = 0; i < B * M * S * S * 3; ++i)
    b.images.push_back(static_cast<float>((i * 37) % 256));
  for (int i = 0; i < B * cfg.proprio_dim; ++i) b.proprio.push_back(0.1f * (i % 7) - 0.3f);
  for (int i = 0; i < B * U; ++i) b.goal.push_back(i % U == i / U ? 1.f : 0.f);
  for (int i = 0; i < B * HA; ++i) b.x0.push_back(0.05f * (i % 40) - 1.f);
  for (int i = 0; i < B * HA; ++i) b.eps.push_back(0.3f * ((i * 13) % 11) - 1.5f);
  b.t = {3, 50, 99};
  for (int i = 0; i < B; ++i)
    for (int j = 0; j < U; ++j) b.skill.push_back(j == 0 ? 0.8f : (j == 1 + (i == 2) ? 0.6f : 0.f));
  std::vector<float> tf(b.t.begin(), b.t.end());
  models::SafeTensorsWriter w;
  w.add_f32("images", {B, M, S, S, 3}, b.images.data());
  w.add_f32("proprio", {B, cfg.proprio_dim}, b.proprio.data());
  w.add_f32("goal", {B, U}, b.goal.data());
  w.add_f32("x0", {B, cfg.horizon, cfg.action_dim}, b.x0.data());
  w.add_f32("eps", {B, cfg.horizon, cfg.action_dim}, b.eps.data());
  w.add_f32("t", {B}, tf.data());
  w.add_f32("skill", {B, U}, b.skill.data());
  w.write((dir / "b.safetensors").string());

  const std::string cmd =
      std::string(SMODP_PARITY_TOOL) + " --params " + (dir / "p.safetensors").string() +
      " --batch " + (dir / "b.safetensors").string() + " --out " +
      (dir / "g.safetensors").string() + " --losses " + (dir / "l.json").string();
  ASSERT_EQ(std::system(cmd.c_str()), 0) << cmd;

  TrainModel model(cfg);
  TensorMap grads;
  const LossTerms l = model.forward_backward(ck.tensors, b, &grads);
  nlohmann::json j;
  std::ifstream(dir / "l.json") >> j;
  EXPECT_DOUBLE_EQ(j["total"].get<double>(), l.total);
  EXPECT_DOUBLE_EQ(j["diff"].get<double>(), l.diff);
  EXPECT_DOUBLE_EQ(j["lb"].get<double>(), l.lb);
  EXPECT_DOUBLE_EQ(j["inter"].get<double>(), l.inter);
  EXPECT_DOUBLE_EQ(j["intra"].get<double>(), l.intra);
  EXPECT_GT(l.inter, 0.0);  // rows 0 and 1 share a skill

  const auto g = models::SafeTensorsFile::read((dir / "g.safetensors").string());
  for (const auto& spec : models::tensor_list(cfg)) {
    if (spec.role == models::TensorRole::kStatistic) {
      EXPECT_EQ(g.find(spec.name), nullptr) << spec.name;
      continue;
    }
    const auto* t = g.find(spec.name);
    ASSERT_NE(t, nullptr) << spec.name;
    EXPECT_EQ(t->shape, std::vector<int64_t>(spec.shape, spec.shape + spec.rank)) << spec.name;
    EXPECT_EQ(g.to_f32(spec.name), grads.at(spec.name)) << spec.name;
  }
  std::filesystem::remove_all(dir);
}

}  // namespace
}  // namespace smodp::trainer
