// The bimanual robot's pipeline as a user runs it: `sim collect --robot bimanual` writes files
// the trainer's ALOHA reader takes with the annotations it writes, and `eval --robot bimanual`
// runs a 14-D policy and writes the report; mismatched models are refused.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>

#include "common/command.h"
#include "smodp/models/config_json.h"
#include "smodp/sim/collect.h"
#include "smodp/trainer/annotations.h"
#include "smodp/trainer/data.h"

namespace smodp::sim {
namespace {

using nlohmann::json;

std::string temp_dir(const std::string& name) {
  const auto d = std::filesystem::temp_directory_path() / ("smodp_bimanual_" + name);
  std::filesystem::remove_all(d);
  std::filesystem::create_directories(d);
  return d.string();
}

std::string cli(const std::string& args) {
  return std::string(SMODP_CLI) + " " + args;
}

TEST(BimanualCollect, WritesEpisodesTheAlohaReaderTakes) {
  const std::string dir = temp_dir("collect");
  const auto r =
      testing::run_command(cli("sim collect --robot bimanual --tasks 1 2 --demos 2 "
                               "--image-size 32 --workers 2 --quiet --out " +
                               dir));
  ASSERT_EQ(r.status, 0) << r.out;
  for (const char* f :
       {"insert_peg_into_socket/episode_0.hdf5", "hand_over_red_cube/episode_1.hdf5",
        "annotations.json", "tasks.json", "skills.json"})
    EXPECT_TRUE(std::filesystem::exists(dir + "/" + f)) << f;
  const auto demos = trainer::read_demos(trainer::expand_data_paths({dir}), trainer::DataOptions{});
  ASSERT_EQ(demos.size(), 4u);
  const auto notes = trainer::AnnotationSet::load(dir + "/annotations.json");
  std::set<std::string> instructions;
  for (const auto& d : demos) {
    EXPECT_EQ(d.layout, trainer::DataLayout::kAloha);
    EXPECT_EQ(d.action_dim, 14);
    EXPECT_EQ(d.proprio_dim, 14);
    EXPECT_EQ(d.n_views(), 4);
    EXPECT_EQ(d.image_size, 32);
    EXPECT_DOUBLE_EQ(d.control_freq, 50.0);
    EXPECT_GT(d.length, 50);
    instructions.insert(d.instruction);
    // The gripper columns are openings in [0, 1], the joints angles that move.
    for (int t = 0; t < d.length; ++t)
      for (int g : {6, 13}) {
        EXPECT_GE(d.actions[t * 14 + g], 0.0f);
        EXPECT_LE(d.actions[t * 14 + g], 1.0f);
      }
    EXPECT_NE(d.actions[0], d.actions[(d.length - 1) * 14]);
    const auto* a = notes.find(d.file_stem, d.instruction, d.name);
    ASSERT_NE(a, nullptr) << d.key();
    EXPECT_EQ(a->task_skill_count, 4) << d.key();
    const auto segs = trainer::to_segments(*a, d.length, d.control_freq, d.key());
    EXPECT_EQ(segs.size(), 4u);
  }
  EXPECT_EQ(instructions.size(), 2u);
  EXPECT_EQ(demos[0].key(), "hand_over_red_cube/episode_0");
  // The ALOHA config takes the data as it is, apart from the image size.
  auto cfg = models::load_config("aloha");
  cfg.image_size = 32;
  EXPECT_NO_THROW(
      trainer::read_demos(trainer::expand_data_paths({dir}), trainer::DataOptions{}, &cfg));
}

TEST(BimanualEval, RunsARandomFourteenDimensionalPolicyAndRefusesOthers) {
  const std::string dir = temp_dir("eval");
  // A small random model with ALOHA's shapes: 4 views of one frame, A = P = 14.
  auto cfg =
      json::parse(std::ifstream(std::string(SMODP_SOURCE_DIR) + "/models/configs/tiny.json"));
  cfg["name"] = "tiny_bimanual";
  cfg["action_dim"] = 14, cfg["proprio_dim"] = 14, cfg["n_views"] = 4, cfg["n_frames"] = 1;
  std::ofstream(dir + "/tiny_bimanual.json") << cfg.dump();
  ASSERT_EQ(testing::run_command(cli("init --config " + dir + "/tiny_bimanual.json -o " + dir +
                                     "/m.safetensors 2>&1"))
                .status,
            0);
  ASSERT_EQ(
      testing::run_command(cli("convert " + dir + "/m.safetensors -o " + dir + "/m.smodp 2>&1"))
          .status,
      0);
  const auto r = testing::run_command(cli("eval --robot bimanual --model " + dir +
                                          "/m.smodp --episodes 1 --tasks 1 --workers 1 --quiet "
                                          "--json " +
                                          dir + "/eval.json"));
  ASSERT_EQ(r.status, 0) << r.out;
  const json j = json::parse(std::ifstream(dir + "/eval.json"));
  EXPECT_EQ(j["robot"], "bimanual");
  EXPECT_EQ(j["episodes"], 1);
  EXPECT_GT(j["chunks"].get<int>(), 10);
  ASSERT_EQ(j["tasks"].size(), 1u);
  EXPECT_EQ(j["tasks"][0]["name"], "insert_peg_into_socket");
  EXPECT_EQ(j["tasks"][0]["episodes"], 1);
  // The single arm's 7-D policy is not one for this robot, and the other way round.
  const auto single = testing::run_command(cli("eval --robot bimanual --episodes 1 --model " +
                                               std::string(SMODP_SOURCE_DIR) +
                                               "/targets/sim/policies/edge_multi.smodp 2>&1"));
  EXPECT_NE(single.status, 0);
  EXPECT_NE(single.out.find("action_dim must be 14"), std::string::npos) << single.out;
  const auto other =
      testing::run_command(cli("eval --episodes 1 --model " + dir + "/m.smodp 2>&1"));
  EXPECT_NE(other.status, 0);
  EXPECT_NE(other.out.find("--robot bimanual"), std::string::npos) << other.out;
  // --robot is explained, and defaults to the single arm.
  const auto help = testing::run_command(cli("sim collect --help"));
  EXPECT_NE(help.out.find("--robot"), std::string::npos) << help.out;
  EXPECT_NE(help.out.find("bimanual: two 6-DoF arms"), std::string::npos) << help.out;
  EXPECT_NE(help.out.find("single"), std::string::npos) << help.out;
  const auto unknown =
      testing::run_command(cli("sim collect --robot tripod --demos 1 --out " + dir + "/x 2>&1"));
  EXPECT_NE(unknown.status, 0);
  EXPECT_NE(unknown.out.find("bimanual"), std::string::npos) << unknown.out;
}

}  // namespace
}  // namespace smodp::sim
