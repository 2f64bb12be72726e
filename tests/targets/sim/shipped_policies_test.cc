// Every policy shipped in targets/sim/policies is one a user can run as its README says: the
// file verifies, the README names it, and `smodp eval` runs it closed loop on the robot its
// action size belongs to (7-D: the single arm, 14-D: the bimanual robot) without a flag for
// the number of actions per chunk, which the file stores.
#include <gtest/gtest.h>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <vector>

#include "common/command.h"

namespace smodp::sim {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

const fs::path kPolicies = fs::path(SMODP_SOURCE_DIR) / "targets/sim/policies";

std::string cli(const std::string& args) {
  return std::string(SMODP_CLI) + " " + args;
}

std::vector<fs::path> shipped_models() {
  std::vector<fs::path> models;
  for (const auto& e : fs::directory_iterator(kPolicies))
    if (e.path().extension() == ".smodp") models.push_back(e.path());
  std::sort(models.begin(), models.end());
  return models;
}

TEST(ShippedPolicies, EachVerifiesIsDocumentedAndRunsClosedLoopOnItsRobot) {
  const auto models = shipped_models();
  ASSERT_FALSE(models.empty()) << kPolicies;
  std::stringstream readme;
  readme << std::ifstream(kPolicies / "README.md").rdbuf();
  const fs::path tmp = fs::temp_directory_path() / "smodp_shipped_policies";
  fs::remove_all(tmp);
  fs::create_directories(tmp);
  for (const auto& m : models) {
    SCOPED_TRACE(m.filename().string());
    EXPECT_NE(readme.str().find(m.filename().string()), std::string::npos);
    const auto v = testing::run_command(cli("verify " + m.string() + " 2>&1"));
    EXPECT_EQ(v.status, 0) << v.out;
    const auto info = testing::run_command(cli("inspect --json " + m.string()));
    ASSERT_EQ(info.status, 0) << info.out;
    const json cfg = json::parse(info.out)["config"];
    const int action_dim = cfg["action_dim"].get<int>();
    ASSERT_TRUE(action_dim == 7 || action_dim == 14) << action_dim;
    EXPECT_GT(cfg["n_exec"].get<int>(), 1);
    const std::string robot = action_dim == 14 ? "bimanual" : "single";
    const std::string report = (tmp / (m.stem().string() + ".json")).string();
    const auto r = testing::run_command(cli("eval --robot " + robot + " --model " + m.string() +
                                            " --episodes 1 --tasks 0 --workers 1 --quiet --json " +
                                            report + " 2>&1"));
    ASSERT_EQ(r.status, 0) << r.out;
    const json j = json::parse(std::ifstream(report));
    EXPECT_EQ(j["episodes"], 1);
    EXPECT_GT(j["chunks"].get<int>(), 0);
  }
}

}  // namespace
}  // namespace smodp::sim
