#include <gtest/gtest.h>

#include <cmath>

#include "smodp/converter/convert.h"
#include "smodp/models/text_encoder.h"

namespace smodp {
namespace {

using converter::ConvertError;
using converter::parse_skills_json;
using converter::parse_tasks_json;

double norm(const std::vector<float>& v) {
  double s = 0.0;
  for (float x : v) s += double(x) * x;
  return std::sqrt(s);
}

TEST(Tables, TasksTakeGivenEmbeddingsOrTheLexicalEncoder) {
  const auto t = parse_tasks_json(
      R"([{"name": "pick", "instruction": "pick up the block"},
          {"name": "open", "instruction": "open it", "embedding": [1, 2, 3, 4]}])",
      4);
  ASSERT_EQ(t.size(), 2u);
  EXPECT_EQ(t[0].embedding, models::lexical_embedding("pick up the block", 4));
  EXPECT_EQ(t[1].embedding, (std::vector<float>{1, 2, 3, 4}));  // kept as given
}

TEST(Tables, SkillsAcceptLabelsOrObjectsAndAreNormalised) {
  const auto k =
      parse_skills_json(R"(["reach", {"label": "grasp", "embedding": [3, 0, 4, 0]}])", 4);
  ASSERT_EQ(k.size(), 2u);
  EXPECT_NEAR(norm(k[0].embedding), 1.0, 1e-6);
  EXPECT_FLOAT_EQ(k[1].embedding[0], 0.6f);
  EXPECT_FLOAT_EQ(k[1].embedding[2], 0.8f);
}

void expect_error(bool tasks, const std::string& json, const std::string& needle) {
  try {
    if (tasks)
      parse_tasks_json(json, 4, "t.json");
    else
      parse_skills_json(json, 4, "s.json");
    FAIL() << "accepted: " << json;
  } catch (const ConvertError& e) {
    EXPECT_NE(std::string(e.what()).find(needle), std::string::npos) << e.what();
  }
}

TEST(Tables, InvalidFilesGiveClearErrors) {
  expect_error(true, "{", "not valid JSON");
  expect_error(true, R"({"name": "x"})", "expected an array");
  expect_error(true, R"([{"instruction": "x"}])", "task 0: missing \"name\"");
  expect_error(true, R"([{"name": "a", "instruction": ""}])", "must not be empty");
  expect_error(true, R"([{"name": "a", "instruction": "x", "embedding": [1, 2]}])",
               "has 2 values, the model's text_dim is 4");
  expect_error(true, R"([{"name": "a", "instruction": "x", "embedding": [1, 2, "3", 4]}])",
               "[2] is not a number");
  expect_error(true, R"([{"name": "a", "instruction": "x", "embedding": [1, 2, 1e300, 4]}])",
               "not finite");
  expect_error(true, R"([{"name": "a", "instruction": "x"}, {"name": "a", "instruction": "y"}])",
               "duplicate task name");
  expect_error(true, R"([{"name": "a", "instruction": "x", "goal": 1}])", "unknown key \"goal\"");
  expect_error(false, R"(["a", "a"])", "duplicate skill label");
  expect_error(false, R"([3])", "must be a string or an object");
  expect_error(false, R"([{"label": "z", "embedding": [0, 0, 0, 0]}])", "is zero");
  expect_error(false, R"([""])", "must not be empty");
}

}  // namespace
}  // namespace smodp
