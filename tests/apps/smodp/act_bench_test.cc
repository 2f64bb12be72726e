// `smodp act` and `smodp bench` as a user runs them: equal seeds print equal bytes, the trace
// holds every intermediate a comparison with another implementation needs, and bench reports
// latency against the machine's floor, the thread count and the resident memory it added.
#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <nlohmann/json.hpp>
#include <string>

#include "common/command.h"

namespace smodp {
namespace {

using Result = testing::CommandResult;

// stdout only, unless `merge` (then stderr too).
Result run(const std::string& args, bool merge = false) {
  return testing::run_command(std::string(SMODP_CLI) + " " + args +
                              (merge ? " 2>&1" : " 2>/dev/null"));
}

class ActBench : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    // One directory per process: ctest runs each test of this suite as its own process, in
    // parallel, and a shared directory let one process read a model another was rewriting.
    dir_ =
        new std::string(::testing::TempDir() + "/smodp_act_bench_test_" + std::to_string(getpid()));
    ASSERT_EQ(std::system(("mkdir -p " + *dir_).c_str()), 0);
    ASSERT_EQ(run("init --config tiny --seed 2 -o " + *dir_ + "/tiny.safetensors").status, 0);
    ASSERT_EQ(run("convert " + *dir_ + "/tiny.safetensors -o " + *dir_ + "/tiny.smodp").status, 0);
    ASSERT_EQ(run("convert " + *dir_ + "/tiny.safetensors -o " + *dir_ +
                  "/tiny_fp32.smodp --quantize none")
                  .status,
              0);
  }
  static void TearDownTestSuite() {
    std::system(("rm -rf " + *dir_).c_str());
    delete dir_;
  }
  static std::string model(const char* name = "tiny") { return *dir_ + "/" + name + ".smodp"; }
  static std::string* dir_;
};
std::string* ActBench::dir_ = nullptr;

TEST_F(ActBench, ActPrintsTheSameBytesForTheSameSeedAndOtherBytesForAnother) {
  const Result a = run("act --model " + model() + " --random --seed 5");
  const Result b = run("act --model " + model() + " --random --seed 5");
  const Result c = run("act --model " + model() + " --random --seed 6");
  ASSERT_EQ(a.status, 0);
  EXPECT_EQ(a.out, b.out);
  EXPECT_NE(a.out, c.out);
  const auto j = nlohmann::json::parse(a.out);
  EXPECT_EQ(j["horizon"].get<int>(), 10);
  EXPECT_EQ(j["action_dim"].get<int>(), 7);
  ASSERT_EQ(j["actions"].size(), 10u);
  for (const auto& row : j["actions"]) {
    ASSERT_EQ(row.size(), 7u);
    for (const auto& v : row) EXPECT_TRUE(std::isfinite(v.get<double>()));
  }
  // Every kernel path prints the same chunk.
  for (const char* k : {"scalar", "auto"})
    EXPECT_EQ(run("act --model " + model() + " --random --seed 5 --kernel " + k).out, a.out) << k;
}

TEST_F(ActBench, TraceHoldsNoiseSkillRoutingAndEveryStep) {
  const std::string trace = *dir_ + "/trace.json";
  ASSERT_EQ(run("act --model " + model() + " --random --seed 7 --trace " + trace).status, 0);
  const auto t = nlohmann::json::parse(std::ifstream(trace));
  EXPECT_EQ(t["noise"].size(), 70u);   // horizon x action_dim
  EXPECT_EQ(t["z_hat"].size(), 32u);   // text_dim
  EXPECT_EQ(t["routing"].size(), 2u);  // one entry per layer with skill routing
  EXPECT_EQ(t["steps"].size(), 10u);   // every DDIM step
}

TEST_F(ActBench, ActRejectsAWrongPathWithAClearError) {
  const Result r = run("act --model " + model() + " --random --seed 1 --fp32", true);
  EXPECT_NE(r.status, 0);
  EXPECT_NE(r.out.find("--quantize none"), std::string::npos) << r.out;
  const Result f = run("act --model " + model("tiny_fp32") + " --random --seed 1 --fp32");
  EXPECT_EQ(f.status, 0);
  const Result missing = run("act --model " + *dir_ + "/nope.smodp --random --seed 1", true);
  EXPECT_NE(missing.status, 0);
}

TEST_F(ActBench, BenchJsonReportsLatencyFloorThreadsAndMemory) {
  for (int threads : {1, 2}) {
    const Result r =
        run("bench --model " + model() + " --chunks 5 --json --threads " + std::to_string(threads));
    ASSERT_EQ(r.status, 0) << r.out;
    const auto j = nlohmann::json::parse(r.out);
    EXPECT_EQ(j["threads"].get<int>(), threads);
    EXPECT_EQ(j["chunks"].get<int>(), 5);
    EXPECT_GT(j["median_ms"].get<double>(), 0.0);
    EXPECT_GE(j["p99_ms"].get<double>(), j["median_ms"].get<double>());
    EXPECT_GT(j["read_gbps"].get<double>(), 0.0);
    EXPECT_GT(j["i8_peak_gmacs"].get<double>(), 0.0);
    EXPECT_GT(j["i8_kernel_gmacs"].get<double>(), 0.0);
    EXPECT_GE(j["floor_ms"].get<double>(), j["memory_floor_ms"].get<double>());
    EXPECT_GE(j["floor_ms"].get<double>(), j["compute_floor_ms"].get<double>());
    EXPECT_GT(j["floor_ms"].get<double>(), 0.0);
    // The JSON rounds each figure to a few decimals.
    const double ratio = j["median_ms"].get<double>() / j["floor_ms"].get<double>();
    EXPECT_NEAR(j["ratio_to_floor"].get<double>(), ratio, 1e-3 * ratio + 1e-2);
    EXPECT_GT(j["weight_bytes"].get<uint64_t>(), 0u);
    EXPECT_GT(j["rss_growth_bytes"].get<uint64_t>(), 0u);
    EXPECT_LE(j["rss_growth_bytes"].get<uint64_t>(), j["rss_bound_bytes"].get<uint64_t>());
  }
  const Result s = run("bench --model " + model() + " --chunks 2 --json --kernel scalar");
  ASSERT_EQ(s.status, 0);
  EXPECT_EQ(nlohmann::json::parse(s.out)["kernel"].get<std::string>(), "scalar");
}

TEST_F(ActBench, BenchFailsClearlyOnBadArguments) {
  const Result missing = run("bench --model " + *dir_ + "/nope.smodp", true);
  EXPECT_NE(missing.status, 0);
  EXPECT_NE(missing.out.find("nope.smodp"), std::string::npos) << missing.out;
  const Result threads = run("bench --model " + model() + " --threads 0", true);
  EXPECT_NE(threads.status, 0);
  EXPECT_NE(threads.out.find("threads"), std::string::npos) << threads.out;
  const Result kernel = run("bench --model " + model() + " --kernel mmx", true);
  EXPECT_NE(kernel.status, 0);
  EXPECT_NE(kernel.out.find("mmx"), std::string::npos) << kernel.out;
}

}  // namespace
}  // namespace smodp
