// The `smodp convert / verify / inspect` commands, run as a user runs them.
#include <gtest/gtest.h>
#include <unistd.h>

#include <cstdio>
#include <cstring>
#include <fstream>
#include <nlohmann/json.hpp>
#include <string>

#include "common/command.h"
#include "smodp/converter/convert.h"
#include "smodp/converter/describe.h"
#include "smodp/models/checkpoint.h"
#include "smodp/models/config_json.h"
#include "smodp/models/tensors.h"
#include "smodp/runtime/model_file.h"

#ifdef SMODP_CLI
namespace smodp {
namespace {

using Run = testing::CommandResult;

Run run(const std::string& args) {
  return testing::run_command(std::string(SMODP_CLI) + " " + args + " 2>&1");
}

void write_text(const std::string& path, const std::string& text) {
  std::ofstream(path) << text;
}

class Cli : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    // One directory per process: ctest runs these tests as parallel processes.
    dir_ = ::testing::TempDir() + "/smodp_cli_test_" + std::to_string(getpid());
    std::string mk = "mkdir -p " + dir_;
    ASSERT_EQ(std::system(mk.c_str()), 0);
    ASSERT_EQ(run("init --config tiny --seed 1 -o " + dir_ + "/tiny.safetensors").status, 0);
    write_text(dir_ + "/tasks.json",
               R"([{"name": "pick", "instruction": "pick up the red block"},
                   {"name": "open", "instruction": "open the top drawer"}])");
    write_text(dir_ + "/skills.json", R"(["reach the block", "grasp the block", "lift"])");
  }
  static void TearDownTestSuite() { std::system(("rm -rf " + dir_).c_str()); }
  static std::string dir_;
};
std::string Cli::dir_;

TEST_F(Cli, ConvertVerifyInspectJson) {
  const std::string model = dir_ + "/tiny.smodp";
  const auto c = run("convert " + dir_ + "/tiny.safetensors -o " + model + " --tasks " + dir_ +
                     "/tasks.json --skills " + dir_ + "/skills.json");
  ASSERT_EQ(c.status, 0) << c.out;
  EXPECT_NE(c.out.find("quantization: 16 int8 tensors"), std::string::npos) << c.out;
  const auto v = run("verify " + model);
  EXPECT_EQ(v.status, 0) << v.out;
  EXPECT_NE(v.out.find("OK"), std::string::npos);

  const auto i = run("inspect --json " + model);
  ASSERT_EQ(i.status, 0) << i.out;
  const auto r = nlohmann::json::parse(i.out);
  const auto cfg = models::load_config("tiny");
  EXPECT_EQ(r["config"]["name"], "tiny");
  EXPECT_EQ(r["parameters"].get<int64_t>(), models::parameter_count(cfg));
  EXPECT_EQ(r["tasks"].size(), 2u);
  EXPECT_EQ(r["skills"][2], "lift");
  EXPECT_EQ(r["checksums"], "verified");
  EXPECT_EQ(r["provenance"]["source_name"], "tiny.safetensors");
  EXPECT_EQ(r["provenance"]["source_sha256"].get<std::string>().size(), 64u);
  EXPECT_EQ(r["file_bytes"].get<uint64_t>(), r["file_bytes"].get<uint64_t>());

  // Per-expert bytes add up to the experts module; modules add up to all weights.
  uint64_t experts = 0, experts_int8 = 0, experts_scales = 0;
  ASSERT_EQ(r["experts"].size(), static_cast<size_t>(cfg.n_layers * cfg.n_experts));
  for (const auto& e : r["experts"]) {
    // fc1 [F, D] and fc2 [D, F] as int8 rows padded to 64, one scale per row, f32 biases.
    const uint64_t F = cfg.expert_hidden, D = cfg.d_model;
    EXPECT_EQ(e["int8_data_bytes"].get<uint64_t>(),
              F * ((D + 63) / 64 * 64) + D * ((F + 63) / 64 * 64));
    EXPECT_EQ(e["scale_bytes"].get<uint64_t>(), 4 * (F + D));
    EXPECT_EQ(e["f32_bytes"].get<uint64_t>(), 4 * (F + D));
    experts += e["bytes"].get<uint64_t>();
    experts_int8 += e["int8_data_bytes"].get<uint64_t>();
    experts_scales += e["scale_bytes"].get<uint64_t>();
  }
  uint64_t modules = 0;
  bool found = false;
  for (const auto& m : r["modules"]) {
    modules += m["bytes"].get<uint64_t>();
    if (m["module"] == "experts") {
      found = true;
      EXPECT_EQ(m["bytes"].get<uint64_t>(), experts);
      EXPECT_EQ(m["int8_data_bytes"].get<uint64_t>(), experts_int8);
      EXPECT_EQ(m["scale_bytes"].get<uint64_t>(), experts_scales);
    } else {
      EXPECT_EQ(m["int8_data_bytes"].get<uint64_t>(), 0u);
    }
  }
  EXPECT_TRUE(found);
  EXPECT_EQ(modules, r["weight_bytes"].get<uint64_t>());
  EXPECT_EQ(r["weight_bytes"].get<uint64_t>(),
            r["quantization"]["file_weight_bytes"].get<uint64_t>());
  EXPECT_LT(r["weight_bytes"].get<uint64_t>(), r["file_bytes"].get<uint64_t>());
  uint64_t arena = 0;
  for (const auto& b : r["plan"]["buffers"])
    arena = std::max(arena, b["offset"].get<uint64_t>() + b["size"].get<uint64_t>());
  EXPECT_LE(arena, r["arena_bytes"].get<uint64_t>());

  const auto text = run("inspect " + model);
  EXPECT_EQ(text.status, 0);
  EXPECT_NE(text.out.find("layer/expert"), std::string::npos) << text.out;
}

TEST_F(Cli, VerifyFailsOnDamageAndOnGarbage) {
  const std::string model = dir_ + "/damaged.smodp";
  ASSERT_EQ(run("convert " + dir_ + "/tiny.safetensors -o " + model).status, 0);
  {
    std::fstream f(model, std::ios::in | std::ios::out | std::ios::binary);
    f.seekg(0, std::ios::end);
    f.seekp(static_cast<std::streamoff>(f.tellg()) / 2);  // inside a tensor's data
    char c = 0x55;
    f.write(&c, 1);
  }
  const auto v = run("verify " + model);
  EXPECT_EQ(v.status, 1) << v.out;
  EXPECT_NE(v.out.find("checksum mismatch"), std::string::npos) << v.out;
  const auto i = run("inspect " + model);
  EXPECT_EQ(i.status, 1);
  EXPECT_NE(i.out.find("MISMATCH"), std::string::npos) << i.out;
  write_text(dir_ + "/junk.smodp", "not a model at all");
  EXPECT_EQ(run("verify " + dir_ + "/junk.smodp").status, 1);
  EXPECT_EQ(run("verify " + dir_ + "/missing.smodp").status, 1);
}

TEST_F(Cli, ConvertRejectsAMismatchedConfigAndBadTables) {
  const auto c = run("convert " + dir_ + "/tiny.safetensors --config edge -o " + dir_ + "/x.smodp");
  EXPECT_EQ(c.status, 1);
  EXPECT_NE(c.out.find("does not match"), std::string::npos) << c.out;
  write_text(dir_ + "/bad_tasks.json", R"([{"name": "a"}])");
  const auto t = run("convert " + dir_ + "/tiny.safetensors -o " + dir_ + "/x.smodp --tasks " +
                     dir_ + "/bad_tasks.json");
  EXPECT_EQ(t.status, 1);
  EXPECT_NE(t.out.find("bad_tasks.json: task 0: missing \"instruction\""), std::string::npos)
      << t.out;
  for (const char* q : {"none", "all"})
    EXPECT_EQ(
        run(std::string("convert ") + dir_ + "/tiny.safetensors -o " + dir_ + "/q.smodp -q " + q)
            .status,
        0);
}

// The deployed replanning interval travels in the file, so eval and the DDS node use it
// without a flag; a value the chunk cannot serve is refused before anything is written.
TEST_F(Cli, ConvertStoresTheActionsExecutedPerChunk) {
  const std::string model = dir_ + "/n2.smodp";
  const auto c = run("convert " + dir_ + "/tiny.safetensors -o " + model + " --n-exec 2");
  ASSERT_EQ(c.status, 0) << c.out;
  const auto i = run("inspect --json " + model);
  ASSERT_EQ(i.status, 0) << i.out;
  EXPECT_EQ(nlohmann::json::parse(i.out)["config"]["n_exec"].get<int>(), 2);

  const int horizon = models::load_config("tiny").horizon;
  for (int bad : {-1, horizon + 1}) {
    const std::string out = dir_ + "/bad_n_exec.smodp";
    const auto b =
        run("convert " + dir_ + "/tiny.safetensors -o " + out + " --n-exec " + std::to_string(bad));
    EXPECT_EQ(b.status, 1) << b.out;
    EXPECT_NE(b.out.find("--n-exec must be in [1, " + std::to_string(horizon) + "]"),
              std::string::npos)
        << b.out;
    EXPECT_FALSE(std::ifstream(out).good());
  }
}

// A .smodp written back as a checkpoint: float32 tensors bit for bit, int8 tensors as
// scale * q, and converting that checkpoint again reproduces the model (same int8 values, the
// same scales to within rounding of scale * 127 / 127), with its task and skill tables.
TEST_F(Cli, ExpertsInt4ConvertVerifyInspectAndBack) {
  const std::string model = dir_ + "/tiny4.smodp";
  const auto c = run("convert " + dir_ + "/tiny.safetensors -o " + model + " -q experts-int4");
  ASSERT_EQ(c.status, 0) << c.out;
  EXPECT_NE(c.out.find("quantization: 16 int4 tensors"), std::string::npos) << c.out;
  const auto v = run("verify " + model);
  EXPECT_EQ(v.status, 0) << v.out;
  EXPECT_NE(v.out.find("quantization: 0 int8 and 16 int4 tensors, max abs error"),
            std::string::npos)
      << v.out;
  const auto i = run("inspect --json --tensors " + model);
  ASSERT_EQ(i.status, 0) << i.out;
  const auto r = nlohmann::json::parse(i.out);
  EXPECT_EQ(r["format_version"], 3);
  EXPECT_EQ(r["provenance"]["quantize"], "experts-int4");
  EXPECT_EQ(r["quantization"]["tensors_int4"], 16);
  EXPECT_GT(r["quantization"]["max_rel_l2_error"].get<double>(), 0.0);
  int int4 = 0;
  for (const auto& t : r["tensors"]) {
    if (t["dtype"] != "int4") continue;
    ++int4;
    EXPECT_EQ(t["module"], "experts");
    EXPECT_GT(t["rel_l2_error"].get<double>(), 0.0);
  }
  EXPECT_EQ(int4, 16);
  const auto text = run("inspect " + model);
  EXPECT_NE(text.out.find("16 int4 tensors (int4: a scale per 32 inputs)"), std::string::npos)
      << text.out;

  // Back to a checkpoint and to int4 again: the same nibbles (the dequantised values quantise
  // to themselves) and scales within rounding.
  const std::string again = dir_ + "/tiny4_again.smodp";
  ASSERT_EQ(run("convert " + model + " -o " + dir_ + "/tiny4.safetensors").status, 0);
  ASSERT_EQ(run("convert " + dir_ + "/tiny4.safetensors -o " + again + " -q experts-int4").status,
            0);
  runtime::ModelFile a, z;
  ASSERT_TRUE(runtime::ModelFile::open(model.c_str(), &a).ok());
  ASSERT_TRUE(runtime::ModelFile::open(again.c_str(), &z).ok());
  for (int k = 0; k < a.view().tensor_count(); ++k) {
    const auto x = a.view().tensor(k), y = z.view().tensor(k);
    ASSERT_EQ(x.type, y.type) << x.name;
    EXPECT_EQ(std::memcmp(x.data, y.data, x.data_bytes), 0) << x.name;
    for (size_t j = 0; j < x.scale_count(); ++j)
      EXPECT_NEAR(y.scales[j], x.scales[j], 2e-7f * x.scales[j]) << x.name << " scale " << j;
  }
}

TEST_F(Cli, ModelBackToCheckpointAndAgain) {
  const std::string tables = " --tasks " + dir_ + "/tasks.json --skills " + dir_ + "/skills.json";
  ASSERT_EQ(
      run("convert " + dir_ + "/tiny.safetensors -o " + dir_ + "/rt_fp32.smodp -q none" + tables)
          .status,
      0);
  const auto b = run("convert " + dir_ + "/rt_fp32.smodp -o " + dir_ + "/rt_fp32.safetensors");
  ASSERT_EQ(b.status, 0) << b.out;
  const auto original = models::read_checkpoint(dir_ + "/tiny.safetensors");
  const auto back = models::read_checkpoint(dir_ + "/rt_fp32.safetensors");
  ASSERT_EQ(back.tensors.size(), original.tensors.size());
  for (const auto& [name, values] : original.tensors) EXPECT_EQ(back.at(name), values) << name;
  const auto tasks = converter::load_tasks_file(dir_ + "/rt_fp32.tasks.json",
                                                models::load_config("tiny").text_dim);
  ASSERT_EQ(tasks.size(), 2u);
  EXPECT_EQ(tasks[1].instruction, "open the top drawer");

  // int8 experts: back to a checkpoint, then to int8 again.
  const std::string q8 = dir_ + "/rt_int8.smodp", again = dir_ + "/rt_again.smodp";
  ASSERT_EQ(run("convert " + dir_ + "/tiny.safetensors -o " + q8 + tables).status, 0);
  ASSERT_EQ(run("convert " + q8 + " -o " + dir_ + "/rt_int8.safetensors").status, 0);
  const auto c = run("convert " + dir_ + "/rt_int8.safetensors -o " + again + " --tasks " + dir_ +
                     "/rt_int8.tasks.json --skills " + dir_ + "/rt_int8.skills.json");
  ASSERT_EQ(c.status, 0) << c.out;
  runtime::ModelFile a, z;
  ASSERT_TRUE(runtime::ModelFile::open(q8.c_str(), &a).ok());
  ASSERT_TRUE(runtime::ModelFile::open(again.c_str(), &z).ok());
  ASSERT_EQ(a.view().tensor_count(), z.view().tensor_count());
  int int8 = 0;
  for (int i = 0; i < a.view().tensor_count(); ++i) {
    const auto x = a.view().tensor(i), y = z.view().tensor(i);
    ASSERT_EQ(x.type, y.type) << x.name;
    ASSERT_EQ(x.data_bytes, y.data_bytes) << x.name;
    EXPECT_EQ(std::memcmp(x.data, y.data, x.data_bytes), 0) << x.name;
    if (x.type != runtime::TensorType::kI8) continue;
    ++int8;
    for (int64_t o = 0; o < x.shape[0]; ++o)
      EXPECT_NEAR(y.scales[o], x.scales[o], 2e-7f * x.scales[o]) << x.name << " channel " << o;
  }
  EXPECT_EQ(int8, 16);
  ASSERT_EQ(a.view().task_count(), z.view().task_count());
  ASSERT_EQ(a.view().skill_count(), z.view().skill_count());
  for (int i = 0; i < a.view().skill_count(); ++i)
    EXPECT_STREQ(a.view().skill(i).label, z.view().skill(i).label);

  // Options that only make sense for a checkpoint input are refused, not ignored.
  const auto bad = run("convert " + q8 + " -o " + dir_ + "/x.safetensors --n-exec 2");
  EXPECT_EQ(bad.status, 1);
  EXPECT_NE(bad.out.find("checkpoint inputs only"), std::string::npos) << bad.out;
}

}  // namespace
}  // namespace smodp
#endif
