// docs/format.md documents the tensor list; this keeps it true: every name pattern of every
// built-in config (and of the dense variant) is in the doc's table, the table has nothing
// else, and the per-config counts match models::tensor_list.
#include <gtest/gtest.h>

#include <fstream>
#include <regex>
#include <set>
#include <sstream>
#include <string>

#include "smodp/models/config_json.h"
#include "smodp/models/tensors.h"

namespace smodp {
namespace {

std::string read_doc() {
  std::ifstream f(std::string(SMODP_SOURCE_DIR) + "/docs/format.md");
  std::stringstream ss;
  ss << f.rdbuf();
  return ss.str();
}

std::string section(const std::string& doc, const std::string& tag) {
  const std::string open = "<!-- " + tag + " -->", close = "<!-- /" + tag + " -->";
  const auto a = doc.find(open), b = doc.find(close);
  if (a == std::string::npos || b == std::string::npos) return "";
  return doc.substr(a + open.size(), b - a - open.size());
}

// "layers.3.experts.2.fc1.weight" -> "layers.{l}.experts.{e}.fc1.weight"
std::string pattern(const std::string& name) {
  std::string p = std::regex_replace(name, std::regex(R"(^layers\.\d+\.)"), "layers.{l}.");
  p = std::regex_replace(p, std::regex(R"(\.experts\.\d+\.)"), ".experts.{e}.");
  return std::regex_replace(p, std::regex(R"(\.stages\.\d+\.)"), ".stages.{i}.");
}

std::vector<models::ModelConfig> configs() {
  std::vector<models::ModelConfig> out;
  for (const auto& n : models::builtin_config_names()) out.push_back(models::load_config(n));
  auto dense = models::load_config("tiny");
  dense.routing = models::RoutingMode::kDense;
  out.push_back(dense);
  auto film = models::load_config("tiny");
  film.goal_film = true;
  out.push_back(film);
  return out;
}

TEST(FormatDoc, TensorTableMatchesTheTensorList) {
  const std::string table = section(read_doc(), "tensor-list");
  ASSERT_FALSE(table.empty()) << "docs/format.md lacks the <!-- tensor-list --> section";
  std::set<std::string> want;
  for (const auto& cfg : configs())
    for (const auto& s : models::tensor_list(cfg)) want.insert(pattern(s.name));
  std::set<std::string> have;
  const std::regex row(R"(^\| `([^`]+)` \|)");
  std::istringstream in(table);
  for (std::string line; std::getline(in, line);) {
    std::smatch m;
    if (std::regex_search(line, m, row)) have.insert(m[1]);
  }
  for (const auto& p : want) EXPECT_TRUE(have.count(p)) << "docs/format.md misses `" << p << "`";
  for (const auto& p : have)
    EXPECT_TRUE(want.count(p)) << "docs/format.md lists unknown `" << p << "`";
}

TEST(FormatDoc, PerConfigCountsMatch) {
  const std::string table = section(read_doc(), "config-sizes");
  ASSERT_FALSE(table.empty()) << "docs/format.md lacks the <!-- config-sizes --> section";
  for (const auto& n : models::builtin_config_names()) {
    const auto cfg = models::load_config(n);
    const std::string line = "| " + n + " | " + std::to_string(models::tensor_count(cfg)) + " | " +
                             std::to_string(models::parameter_count(cfg)) + " |";
    EXPECT_NE(table.find(line), std::string::npos) << "expected the row: " << line;
  }
}

}  // namespace
}  // namespace smodp
