#include "smodp/models/config_json.h"

#include <gtest/gtest.h>

#include "smodp/models/tensors.h"

namespace smodp::models {
namespace {

std::string error_of(const std::string& json) {
  try {
    config_from_json(json);
  } catch (const ConfigError& e) {
    return e.what();
  }
  return "";
}

TEST(ConfigJson, BuiltinsLoadAndRoundTrip) {
  const auto names = builtin_config_names();
  ASSERT_EQ(names.size(), 5u);
  for (const auto& n : names) {
    const auto c = load_config(n);
    EXPECT_EQ(std::string(c.name), n);
    EXPECT_EQ(config_from_json(config_to_json(c)), c) << n;
  }
}

TEST(ConfigJson, PaperScaleIsAbout400MParameters) {
  const auto c = load_config("paper");
  EXPECT_EQ(c.d_model, 1024);
  EXPECT_EQ(c.n_layers, 6);
  EXPECT_EQ(c.n_experts, 4);
  EXPECT_EQ(c.top_k, 2);
  EXPECT_EQ(c.horizon, 10);
  const double p = static_cast<double>(parameter_count(c));
  EXPECT_GT(p, 380e6);
  EXPECT_LT(p, 430e6);
}

TEST(ConfigJson, AlohaIsBimanualWithFourCamerasOfThreeFrames) {
  const auto c = load_config("aloha");
  EXPECT_EQ(c.action_dim, 14);
  EXPECT_EQ(c.n_views, 4);
  EXPECT_EQ(c.n_frames, 3);
}

// The bimanual robot's trainable config: aloha's cameras and actions at edge's width.
TEST(ConfigJson, AlohaEdgeIsEdgeWithAlohasCamerasAndActions) {
  const auto c = load_config("aloha_edge");
  const auto e = load_config("edge");
  EXPECT_EQ(c.action_dim, 14);
  EXPECT_EQ(c.proprio_dim, 14);
  EXPECT_EQ(c.n_views, 4);
  EXPECT_EQ(c.n_frames, 1);
  EXPECT_EQ(c.d_model, e.d_model);
  EXPECT_EQ(c.n_layers, e.n_layers);
  EXPECT_EQ(c.expert_hidden, e.expert_hidden);
}

TEST(ConfigJson, UnknownKeyIsNamed) {
  const auto e = error_of(R"({"d_modle": 64})");
  EXPECT_NE(e.find("d_modle"), std::string::npos) << e;
  EXPECT_NE(e.find("unknown"), std::string::npos) << e;
}

TEST(ConfigJson, InconsistentValuesAreNamed) {
  EXPECT_NE(error_of(R"({"top_k": 5, "n_experts": 4})").find("top_k"), std::string::npos);
  EXPECT_NE(error_of(R"({"d_model": 66, "n_heads": 4})").find("n_heads"), std::string::npos);
  EXPECT_NE(error_of(R"({"tokens_per_view": 3})").find("tokens_per_view"), std::string::npos);
  EXPECT_NE(error_of(R"({"pool_cells": 8})").find("pool_cells"), std::string::npos);
  EXPECT_NE(error_of(R"({"pool_cells": -4})").find("pool_cells"), std::string::npos);
  EXPECT_NE(error_of(R"({"pool_cells": 4, "tokens_per_view": 3})").find("must divide pool_cells"),
            std::string::npos);
  EXPECT_NE(error_of(R"({"attention": "sparse"})").find("attention"), std::string::npos);
  EXPECT_NE(error_of(R"({"n_layers": "six"})").find("n_layers"), std::string::npos);
  EXPECT_NE(error_of(R"({"infer_steps": 7})").find("infer_steps"), std::string::npos);
  EXPECT_NE(error_of(R"({"image_size": 60})").find("image_size"), std::string::npos);
  EXPECT_NE(error_of(R"({"cnn_channels": [6, 16]})").find("gn_groups"), std::string::npos);
  EXPECT_NE(error_of(R"({"intra_layers": [5]})").find("intra_layers"), std::string::npos);
  EXPECT_NE(error_of(R"({"load_balance": "chunks"})").find("load_balance"), std::string::npos);
  EXPECT_NE(error_of("[1, 2]").find("object"), std::string::npos);
  EXPECT_NE(error_of("{").find("JSON"), std::string::npos);
}

TEST(ConfigJson, ModesParse) {
  const auto c = config_from_json(
      R"({"attention": "causal", "routing": "noise", "renormalize_gates": true,
          "intra_layers": [0], "load_balance": "context_and_chunks"})");
  EXPECT_EQ(c.attention, AttentionMode::kCausal);
  EXPECT_EQ(c.load_balance, LoadBalance::kContextAndChunks);
  EXPECT_EQ(config_from_json(config_to_json(c, -1)).load_balance, LoadBalance::kContextAndChunks);
  EXPECT_EQ(c.routing, RoutingMode::kNoise);
  EXPECT_TRUE(c.renormalize_gates);
  EXPECT_TRUE(c.intra_layer(0));
  EXPECT_FALSE(c.intra_layer(1));
}

TEST(ConfigJson, PoolCellsConcatenateCellsIntoFewerTokens) {
  const auto c = config_from_json(R"({"tokens_per_view": 1, "pool_cells": 4})");
  EXPECT_EQ(c.pool_grid(), 2);
  EXPECT_EQ(c.cells_per_token(), 4);
  EXPECT_EQ(c.vision_token_width(), 4 * c.cnn_out_channels());
  EXPECT_EQ(c.vision_tokens(), c.n_views * c.n_frames);
  EXPECT_EQ(config_from_json(config_to_json(c, -1)), c);
  // Absent means a token per cell, and a config without it writes none (older readers).
  const auto d = load_config("tiny");
  EXPECT_EQ(d.vision_token_width(), d.cnn_out_channels());
  EXPECT_EQ(config_to_json(d, -1).find("pool_cells"), std::string::npos);
}

TEST(ConfigJson, PredictionIsEpsilonUnlessSaidAndRoundTrips) {
  const auto d = load_config("tiny");
  EXPECT_EQ(d.prediction, Prediction::kEpsilon);
  EXPECT_EQ(config_to_json(d, -1).find("prediction"), std::string::npos);
  const auto v = config_from_json(R"({"prediction": "v"})");
  EXPECT_EQ(v.prediction, Prediction::kV);
  EXPECT_EQ(config_from_json(config_to_json(v, -1)), v);
  EXPECT_NE(v, d);
  // The same weights serve either target, so a run may start from the other's checkpoint.
  ModelConfig w = d;
  w.prediction = Prediction::kV;
  EXPECT_TRUE(same_network(d, w));
  try {
    config_from_json(R"({"prediction": "x0"})");
    FAIL();
  } catch (const ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find("prediction"), std::string::npos) << e.what();
  }
}

TEST(ConfigJson, GoalFilmAddsOneLinearAndIsAbsentByDefault) {
  const auto c = config_from_json(R"({"goal_film": true})");
  EXPECT_TRUE(c.goal_film);
  EXPECT_EQ(config_from_json(config_to_json(c, -1)), c);
  int film = 0;
  for (const auto& s : tensor_list(c))
    if (std::string(s.name).rfind("ctx.film.", 0) == 0) {
      ++film;
      EXPECT_EQ(s.shape[0], c.d_model) << s.name;
    }
  EXPECT_EQ(film, 2);
  const auto d = load_config("tiny");
  EXPECT_FALSE(d.goal_film);
  EXPECT_EQ(config_to_json(d, -1).find("goal_film"), std::string::npos);
  EXPECT_EQ(tensor_list(config_from_json("{}")).size() + 2, tensor_list(c).size());
  EXPECT_NE(error_of(R"({"goal_film": 1})").find("goal_film"), std::string::npos);
}

TEST(ConfigJson, MissingFileNamesBuiltins) {
  try {
    load_config("/nonexistent/x.json");
    FAIL();
  } catch (const ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find("tiny"), std::string::npos);
  }
}

}  // namespace
}  // namespace smodp::models
