#include "smodp/models/tensors.h"

#include <gtest/gtest.h>

#include <set>
#include <string>

namespace smodp::models {
namespace {

ModelConfig tiny_like() {
  ModelConfig c;  // the defaults are a valid tiny-scale model
  return c;
}

TEST(Tensors, NamesAreUniqueAndShapesPositive) {
  const auto list = tensor_list(tiny_like());
  std::set<std::string> names;
  for (const auto& t : list) {
    EXPECT_TRUE(names.insert(t.name).second) << t.name;
    for (int i = 0; i < t.rank; ++i) EXPECT_GT(t.shape[i], 0) << t.name;
  }
  EXPECT_EQ(static_cast<int>(list.size()), tensor_count(tiny_like()));
}

TEST(Tensors, LinearWeightsAreOutByIn) {
  const auto c = tiny_like();
  for (const auto& t : tensor_list(c)) {
    if (std::string(t.name) == "layers.1.experts.3.fc1.weight") {
      EXPECT_EQ(t.shape[0], c.expert_hidden);
      EXPECT_EQ(t.shape[1], c.d_model);
      EXPECT_TRUE(t.is_expert());
      EXPECT_EQ(t.layer, 1);
      EXPECT_EQ(t.expert, 3);
      return;
    }
  }
  FAIL() << "expert weight not listed";
}

TEST(Tensors, ExpertCountMatchesConfig) {
  auto c = tiny_like();
  c.n_experts = 6;
  int experts = 0;
  for (const auto& t : tensor_list(c)) experts += t.is_expert() && t.is_linear();
  EXPECT_EQ(experts, 2 * 6 * c.n_layers);
}

TEST(Tensors, DenseRoutingHasNoRouterAndSameActiveWidth) {
  auto c = tiny_like();
  c.routing = RoutingMode::kDense;
  bool ffn = false;
  for (const auto& t : tensor_list(c)) {
    EXPECT_NE(t.module, Module::kRouter);
    EXPECT_NE(t.module, Module::kExpert);
    if (std::string(t.name) == "layers.0.ffn.fc1.weight") {
      ffn = true;
      EXPECT_EQ(t.shape[0], c.top_k * c.expert_hidden);
    }
  }
  EXPECT_TRUE(ffn);
}

TEST(Tensors, ContextPositionsCoverEveryContextToken) {
  auto c = tiny_like();
  c.n_frames = 3;
  for (const auto& t : tensor_list(c))
    if (std::string(t.name) == "ctx.pos") {
      EXPECT_EQ(t.shape[0], c.n_views * 3 * 4 + 2);
    }
}

TEST(Tensors, StatisticsAreNotParameters) {
  const auto c = tiny_like();
  int64_t all = 0;
  for (const auto& t : tensor_list(c)) all += t.numel();
  EXPECT_EQ(all - parameter_count(c), 2 * 3 + 2 * c.proprio_dim + 2 * c.action_dim);
}

}  // namespace
}  // namespace smodp::models
