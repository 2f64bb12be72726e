// Skill annotations (the VLM prompt's JSON) and text-embedding tables.
#include <gtest/gtest.h>

#include <cmath>
#include <fstream>

#include "fixture.h"
#include "smodp/models/safetensors.h"
#include "smodp/models/text_encoder.h"
#include "smodp/trainer/annotations.h"
#include "smodp/trainer/embeddings.h"
#include "smodp/trainer/sampler.h"

namespace smodp::trainer {
namespace {

DemoAnnotation annotation(std::vector<std::pair<double, double>> bounds, int count = -1) {
  DemoAnnotation a;
  a.task_skill_count = count >= 0 ? count : static_cast<int>(bounds.size());
  for (size_t i = 0; i < bounds.size(); ++i)
    a.skills.push_back({static_cast<int>(i + 1), bounds[i].first, bounds[i].second,
                        "skill " + std::to_string(i + 1)});
  return a;
}

std::string segment_error(const DemoAnnotation& a, int length = 147, double freq = 20) {
  try {
    to_segments(a, length, freq, "f.hdf5:demo_4");
  } catch (const AnnotationError& e) {
    return e.what();
  }
  return "";
}

TEST(Annotations, ParsesPromptJsonAndFindsDemos) {
  const std::string text = R"({
    "libero_kitchen_demo/demo_0": {"task_skill_count": 2, "skill_details": [
      {"skill_number": 1, "temporal_boundary": [0, 3.5], "description": "pick up bowl"},
      {"skill_number": 2, "temporal_boundary": [3.5, 7.5], "description": "place bowl on plate"}]},
    "put the bowl on the plate/demo_1": {"task_skill_count": 1, "skill_details": [
      {"skill_number": 1, "temporal_boundary": [0.0, 2.0], "description": "approach bowl"}]}
  })";
  const auto set = AnnotationSet::parse(text, "ann.json");
  ASSERT_EQ(set.entries().size(), 2u);
  const DemoAnnotation* a = set.find("libero_kitchen_demo", "x", "demo_0");
  ASSERT_NE(a, nullptr);
  EXPECT_EQ(a->task_skill_count, 2);
  EXPECT_EQ(a->skills[1].description, "place bowl on plate");
  EXPECT_DOUBLE_EQ(a->skills[1].start_s, 3.5);
  // Falls back to "<instruction>/demo_<i>".
  EXPECT_NE(set.find("other_file", "put the bowl on the plate", "demo_1"), nullptr);
  EXPECT_EQ(set.find("other_file", "put the bowl on the plate", "demo_0"), nullptr);

  // 147 steps at 20 Hz = 7.35 s, annotated to 7.5 s in the prompt's 0.5 s units.
  const auto seg = to_segments(*a, 147, 20, "d");
  ASSERT_EQ(seg.size(), 2u);
  EXPECT_EQ(seg[0].label, "pick up bowl");
  EXPECT_EQ(seg[0].start, 0);
  EXPECT_EQ(seg[0].end, 70);
  EXPECT_EQ(seg[1].start, 70);
  EXPECT_EQ(seg[1].end, 147);
}

TEST(Annotations, MalformedJsonNamesTheEntry) {
  auto err = [](const std::string& text) {
    try {
      AnnotationSet::parse(text, "ann.json");
    } catch (const AnnotationError& e) {
      return std::string(e.what());
    }
    return std::string();
  };
  EXPECT_NE(err("{not json").find("not valid JSON"), std::string::npos);
  EXPECT_NE(err(R"({"a/demo_0": {"skill_details": []}})")
                .find("\"a/demo_0\": missing integer \"task_skill_count\""),
            std::string::npos);
  EXPECT_NE(err(R"({"a/demo_0": {"task_skill_count": 1, "skill_details": [
      {"skill_number": 1, "temporal_boundary": [0], "description": "x"}]}})")
                .find("temporal_boundary"),
            std::string::npos);
  EXPECT_NE(err(R"({"a/demo_0": {"task_skill_count": 1, "skill_details": [
      {"skill_number": 1, "temporal_boundary": [0, 1]}]}})")
                .find("description"),
            std::string::npos);
}

TEST(Annotations, ValidationErrorsNameTheDemo) {
  struct Case {
    DemoAnnotation a;
    const char* expect;
  };
  const std::vector<Case> cases = {
      {annotation({{0, 3}, {3, 7.5}}, 3), "task_skill_count is 3 but 2 skills"},
      {annotation({{0, 3}, {3.5, 7.5}}), "gap: starts at 3.5 s"},
      {annotation({{0, 3.5}, {3, 7.5}}), "overlap: starts at 3 s"},
      {annotation({{0.5, 3}, {3, 7.5}}), "starts at 0.5 s, not at 0"},
      {annotation({{0, 3}, {3, 5}}), "the skills end at 5 s but the demo lasts 7.35 s"},
      {annotation({{0, 3}, {3, 9}}), "must cover the whole demo"},
      {annotation({{0, 3}, {3, 3}, {3, 7.5}}), "empty or reversed boundary"},
      {annotation({}), "no skills annotated"},
  };
  for (const auto& c : cases) {
    const std::string msg = segment_error(c.a);
    EXPECT_NE(msg.find("f.hdf5:demo_4"), std::string::npos) << msg;
    EXPECT_NE(msg.find(c.expect), std::string::npos) << c.expect << " | " << msg;
  }
  DemoAnnotation swapped = annotation({{0, 3}, {3, 7.5}});
  swapped.skills[0].number = 2;
  EXPECT_NE(segment_error(swapped).find("skill_number is 2, expected 1"), std::string::npos);
  // Rounding to steps decides contiguity: 3.01 s and 3.0 s are the same step at 20 Hz.
  EXPECT_EQ(segment_error(annotation({{0, 3.01}, {3.0, 7.5}})), "");
}

TEST(Annotations, TrainingSetNeedsEveryDemoAnnotated) {
  const std::string dir = test::temp_dir("ann_set");
  test::FixtureOptions o;
  test::write_fixture(dir + "/task_a.hdf5", o);
  const auto demos = read_demo_file(dir + "/task_a.hdf5", DataOptions{});
  EmbeddingTable lex(32);
  const auto good = AnnotationSet::parse(test::fixture_annotations("task_a", o), "ann.json");
  const TrainingSet set = build_training_set(demos, good, lex);
  ASSERT_EQ(set.labels.size(), 2u);
  EXPECT_EQ(set.labels[0], "pick up red cup");  // sorted
  EXPECT_EQ(set.step_label[1][9], 0);
  EXPECT_EQ(set.step_label[1][10], 1);
  ASSERT_EQ(set.tasks.size(), 1u);
  EXPECT_EQ(set.task_embedding[0], models::lexical_embedding(o.instruction, 32));

  test::FixtureOptions two = o;
  two.demos = 2;  // annotations for demo_0 and demo_1 only
  const auto partial = AnnotationSet::parse(test::fixture_annotations("task_a", two), "ann.json");
  try {
    build_training_set(demos, partial, lex);
    FAIL() << "expected an error for demo_2";
  } catch (const AnnotationError& e) {
    EXPECT_NE(std::string(e.what()).find("no annotation for " + dir + "/task_a.hdf5:demo_2"),
              std::string::npos)
        << e.what();
  }
}

TEST(Embeddings, LexicalFallbackJsonAndSafetensorsTables) {
  EmbeddingTable lex(16);
  EXPECT_FALSE(lex.has_table());
  EXPECT_EQ(lex.embed("pick up red cup"), models::lexical_embedding("pick up red cup", 16));

  const std::string dir = test::temp_dir("emb");
  std::ofstream(dir + "/t.json") << R"({"pick up": [1, 2, 2, 0], "place": [0, 0, 0, 3]})";
  const auto j = EmbeddingTable::load(dir + "/t.json", 4);
  EXPECT_EQ(j.size(), 2u);
  EXPECT_EQ(j.embed("pick up"), (std::vector<float>{1, 2, 2, 0}));
  EXPECT_EQ(unit_vector(j.embed("pick up")), (std::vector<float>{1.0f / 3, 2.0f / 3, 2.0f / 3, 0}));
  EXPECT_THROW(j.embed("open drawer"), EmbeddingError);
  EXPECT_THROW(EmbeddingTable::load(dir + "/t.json", 5), EmbeddingError);

  models::SafeTensorsWriter w;
  const float data[] = {1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0};
  w.add_f32("embeddings", {3, 4}, data);
  w.set_metadata("labels", R"(["a", "b", "c"])");
  w.write(dir + "/t.safetensors");
  const auto s = EmbeddingTable::load(dir + "/t.safetensors", 4);
  EXPECT_EQ(s.size(), 3u);
  EXPECT_EQ(s.embed("c"), (std::vector<float>{0, 0, 1, 0}));
  w.set_metadata("labels", R"(["a", "b"])");
  w.write(dir + "/bad.safetensors");
  EXPECT_THROW(EmbeddingTable::load(dir + "/bad.safetensors", 4), EmbeddingError);
}

}  // namespace
}  // namespace smodp::trainer
