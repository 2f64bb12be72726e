// The annotator's parsing, validation, prompts and file tools, without a server.
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <regex>
#include <set>

#include "internal.h"
#include "prompts.h"
#include "smodp/annotate/annotate.h"

namespace smodp::annotate {
namespace {

const char* kGood = R"({"task_skill_count": 3, "skill_details": [
  {"skill_number": 1, "temporal_boundary": [0, 2.5], "description": "approach bowl"},
  {"skill_number": 2, "temporal_boundary": [2.5, 4.0], "description": "pick up bowl"},
  {"skill_number": 3, "temporal_boundary": [4.0, 7.5], "description": "place bowl on plate"}]})";

SkillAnnotation good() {
  return annotation_from_json(kGood);
}

bool any_contains(const std::vector<std::string>& v, const std::string& s) {
  for (const auto& x : v)
    if (x.find(s) != std::string::npos) return true;
  return false;
}

TEST(AnnotateParse, JsonAfterAnswerMarkerWithProseAndTrailingText) {
  const std::string text = std::string("Let me look at the frames.\n<ANSWER> The robot first ") +
                           "approaches {the bowl}, then ... </ANSWER>\n" + kGood +
                           "\nI hope this helps.";
  const SkillAnnotation a = parse_answer(text);
  ASSERT_EQ(a.skills.size(), 3u);
  EXPECT_EQ(a.task_skill_count, 3);
  EXPECT_EQ(a.skills[2].description, "place bowl on plate");
  EXPECT_DOUBLE_EQ(a.skills[1].start, 2.5);
  EXPECT_DOUBLE_EQ(a.skills[2].end, 7.5);
}

TEST(AnnotateParse, CodeFencesThinkingAndDoubledBraces) {
  EXPECT_EQ(
      parse_answer(std::string("<ANSWER>x</ANSWER>\n```json\n") + kGood + "\n```").skills.size(),
      3u);
  // The thinking block may quote a wrong draft; only what follows it counts.
  const std::string think =
      "<think>draft: {\"task_skill_count\": 1, \"skill_details\": []}</think><answer>ok</answer>";
  EXPECT_EQ(parse_answer(think + kGood).skills.size(), 3u);
  // Models sometimes copy the template's {{ }} escapes.
  EXPECT_EQ(parse_answer(std::string("<ANSWER>.</ANSWER>{") + kGood + "}").skills.size(), 3u);
  // No marker at all: the first object with skill_details anywhere.
  EXPECT_EQ(parse_answer(std::string("Here: ") + kGood).skills.size(), 3u);
  // Integral floats are integers.
  EXPECT_EQ(parse_answer(R"({"task_skill_count": 1.0, "skill_details": [{"skill_number": 1.0,
      "temporal_boundary": [0, 1], "description": "open drawer"}]})")
                .task_skill_count,
            1);
}

TEST(AnnotateParse, BadAnswersSayWhatIsWrong) {
  try {
    parse_answer("<ANSWER> The robot approaches the bowl and picks it up. </ANSWER>");
    FAIL() << "prose only must not parse";
  } catch (const AnnotateError& e) {
    EXPECT_NE(std::string(e.what()).find("no JSON object"), std::string::npos) << e.what();
  }
  EXPECT_THROW(parse_answer(std::string(kGood).substr(0, 80)), AnnotateError);  // truncated
  try {
    parse_answer(R"(<ANSWER>.</ANSWER> {"task_skill_count": 1, "skill_details": [
      {"skill_number": 1, "temporal_boundary": "0-2", "description": "x"}]})");
    FAIL();
  } catch (const AnnotateError& e) {
    EXPECT_NE(std::string(e.what()).find("temporal_boundary"), std::string::npos) << e.what();
  }
  EXPECT_THROW(parse_answer(R"({"skill_details": []})"), AnnotateError);  // no count
  EXPECT_THROW(parse_answer("{\"a\": 1}"), AnnotateError);
}

TEST(AnnotateValidate, AcceptsAGoodAnswer) {
  EXPECT_TRUE(validate_annotation(good(), 7.5).empty());
  const SkillAnnotation t = good();
  EXPECT_TRUE(validate_annotation(good(), 7.5, &t).empty());
}

TEST(AnnotateValidate, CountsAndNumbering) {
  SkillAnnotation a = good();
  a.task_skill_count = 4;
  EXPECT_TRUE(any_contains(validate_annotation(a, 7.5), "task_skill_count is 4"));
  a = good();
  a.skills[1].number = 3;
  EXPECT_TRUE(any_contains(validate_annotation(a, 7.5), "skill 2 has skill_number 3"));
  a = good();
  a.skills.pop_back();
  a.task_skill_count = 2;
  a.skills.back().end = 7.5;
  EXPECT_TRUE(validate_annotation(a, 7.5).empty());
  const SkillAnnotation t = good();
  EXPECT_TRUE(any_contains(validate_annotation(a, 7.5, &t), "the task has 3 skills"));
  EXPECT_TRUE(any_contains(validate_annotation(SkillAnnotation{}, 7.5), "empty"));
}

TEST(AnnotateValidate, BoundariesOrderedContiguousOnGridAndCovering) {
  SkillAnnotation a = good();
  a.skills[1].start = 2.0;  // overlaps skill 1
  EXPECT_TRUE(any_contains(validate_annotation(a, 7.5), "overlap"));
  a = good();
  a.skills[1].start = 3.0;  // gap after skill 1
  EXPECT_TRUE(any_contains(validate_annotation(a, 7.5), "gap between skills 1 and 2"));
  a = good();
  a.skills[1].end = a.skills[2].start = 2.5;  // empty skill 2
  EXPECT_TRUE(any_contains(validate_annotation(a, 7.5), "not before its end"));
  a = good();
  a.skills[0].end = a.skills[1].start = 2.3;
  EXPECT_TRUE(any_contains(validate_annotation(a, 7.5), "not a multiple of 0.5"));
  a = good();
  a.skills[0].start = 0.5;
  EXPECT_TRUE(any_contains(validate_annotation(a, 7.5), "skill 1 starts at 0.5"));
  a = good();
  EXPECT_TRUE(any_contains(validate_annotation(a, 8.0), "cover the whole 8.0-second video"));
  EXPECT_TRUE(any_contains(validate_annotation(a, 7.0), "outside the video"));
}

TEST(AnnotateValidate, TemplateDescriptionsUnchanged) {
  const SkillAnnotation t = good();
  SkillAnnotation a = good();
  a.skills[1].description = "grasp bowl";
  EXPECT_TRUE(
      any_contains(validate_annotation(a, 7.5, &t),
                   "described as \"grasp bowl\" but the given skill 2 is \"pick up bowl\""));
  // Case, spacing and a final period are not changes; the template's text is kept.
  a.skills[1].description = "  Pick  up bowl. ";
  std::vector<std::string> problems;
  ASSERT_TRUE(accept_annotation(&a, 7.5, &t, &problems)) << problems.size();
  EXPECT_EQ(a.skills[1].description, "pick up bowl");
}

TEST(AnnotateValidate, RoundedDuration) {
  EXPECT_DOUBLE_EQ(rounded_duration(150, 20), 7.5);
  EXPECT_DOUBLE_EQ(rounded_duration(153, 20), 7.5);  // 7.65 -> 7.5
  EXPECT_DOUBLE_EQ(rounded_duration(155, 20), 8.0);  // 7.75 -> 8.0 (halves round up)
  EXPECT_DOUBLE_EQ(rounded_duration(3, 20), 0.5);    // never below one unit
  EXPECT_DOUBLE_EQ(rounded_duration(100, 10), 10.0);
  EXPECT_THROW(rounded_duration(0, 20), AnnotateError);
}

TEST(AnnotatePrompts, CarryThePaperWordingAndFillEveryPlaceholder) {
  const std::string d = prompts::kDiscovery, s = prompts::kSegmentation;
  EXPECT_NE(d.find("1. Identify the primitive actions involved in the task (e.g., approach, "
                   "pick up, place)."),
            std::string::npos);
  EXPECT_NE(d.find("Do not use \"and\" to connect multiple actions in one boundary."),
            std::string::npos);
  EXPECT_NE(s.find("it has been segmented into {skill_count} skills: {skill_description}."),
            std::string::npos);
  EXPECT_NE(s.find("    - Skill must be temporally contiguous and non-overlapping."),
            std::string::npos);
  const std::map<std::string, std::string> vals = {{"task_name", "put the bowl on the plate"},
                                                   {"object_list_str", "bowl, plate"},
                                                   {"time_length", "7.5"},
                                                   {"skill_count", "3"},
                                                   {"skill_description", "1. \"a\""}};
  for (const std::string& p : {d, s}) {
    const std::string filled = detail::fill_prompt(p, vals);
    EXPECT_FALSE(std::regex_search(filled, std::regex(R"(\{[a-z_]+\})"))) << filled;
    EXPECT_NE(filled.find("Task: put the bowl on the plate\n"), std::string::npos);
    EXPECT_NE(filled.find("Ensure boundaries cover the entire 7.5-second duration."),
              std::string::npos);
    EXPECT_NE(filled.find("\"task_skill_count\": <int>"), std::string::npos);
  }
}

TEST(AnnotateHelpers, Base64UrlAndCompletionText) {
  const std::string s = "Man";
  EXPECT_EQ(detail::base64_encode(reinterpret_cast<const uint8_t*>(s.data()), 3), "TWFu");
  EXPECT_EQ(detail::base64_encode(reinterpret_cast<const uint8_t*>("Ma"), 2), "TWE=");
  EXPECT_EQ(detail::base64_encode(reinterpret_cast<const uint8_t*>("M"), 1), "TQ==");
  EXPECT_EQ(detail::chat_completions_url("http://h:8000"), "http://h:8000/v1/chat/completions");
  EXPECT_EQ(detail::chat_completions_url("http://h:8000/v1/"), "http://h:8000/v1/chat/completions");
  EXPECT_EQ(detail::completion_text(R"({"choices":[{"message":{"content":"hi"}}]})"), "hi");
  EXPECT_EQ(
      detail::completion_text(
          R"({"choices":[{"message":{"content":[{"type":"text","text":"a"},{"type":"text","text":"b"}]}}]})"),
      "ab");
  EXPECT_THROW(detail::completion_text("{\"error\": \"x\"}"), AnnotateError);
  EXPECT_EQ(detail::format_seconds(7.5), "7.5");
  EXPECT_EQ(detail::format_seconds(8), "8.0");
  EXPECT_EQ(detail::format_seconds(0.25), "0.25");
}

AnnotationFile sample_file() {
  AnnotationFile f;
  for (int i = 0; i < 10; ++i) f["task_a/demo_" + std::to_string(i)] = good();
  SkillAnnotation b;
  b.task_skill_count = 2;
  b.skills = {{1, 0, 3, "open drawer"}, {2, 3, 6, "close drawer"}};
  for (int i = 0; i < 10; ++i) f["task_b/demo_" + std::to_string(i)] = b;
  return f;
}

TEST(AnnotateFile, RoundTripIsTheTrainerFormat) {
  const std::string path =
      (std::filesystem::temp_directory_path() / "smodp_annot_roundtrip.json").string();
  write_annotation_file(sample_file(), path);
  const AnnotationFile back = read_annotation_file(path);
  ASSERT_EQ(back.size(), 20u);
  EXPECT_EQ(annotation_to_json(back.at("task_b/demo_3")),
            annotation_to_json(sample_file().at("task_b/demo_3")));
  EXPECT_EQ(annotation_to_json(good()),
            R"({"skill_details":[{"description":"approach bowl","skill_number":1,)"
            R"("temporal_boundary":[0.0,2.5]},{"description":"pick up bowl","skill_number":2,)"
            R"("temporal_boundary":[2.5,4.0]},{"description":"place bowl on plate",)"
            R"("skill_number":3,"temporal_boundary":[4.0,7.5]}],"task_skill_count":3})");
  std::filesystem::remove(path);
}

TEST(AnnotateCorrupt, LabelsFromTheSameFile) {
  const AnnotationFile in = sample_file();
  CorruptOptions o;
  o.label_fraction = 0.3;
  o.seed = 7;
  CorruptStats st;
  const AnnotationFile out = corrupt_annotations(in, o, &st);
  EXPECT_EQ(st.segments, 50);
  EXPECT_EQ(st.labels_changed, 15);
  std::set<std::string> labels;
  for (const auto& [k, a] : in)
    for (const auto& s : a.skills) labels.insert(s.description);
  int changed = 0;
  for (const auto& [k, a] : out) {
    EXPECT_TRUE(validate_annotation(a, a.skills.back().end).empty()) << k;  // timing untouched
    for (size_t i = 0; i < a.skills.size(); ++i) {
      EXPECT_TRUE(labels.count(a.skills[i].description)) << a.skills[i].description;
      changed += a.skills[i].description != in.at(k).skills[i].description;
    }
  }
  EXPECT_EQ(changed, 15);
  EXPECT_EQ(annotation_to_json(corrupt_annotations(in, o).at("task_a/demo_4")),
            annotation_to_json(out.at("task_a/demo_4")));  // the seed reproduces it
  o.seed = 8;
  bool differs = false;
  const AnnotationFile other = corrupt_annotations(in, o);
  for (const auto& [k, a] : other)
    differs |= annotation_to_json(a) != annotation_to_json(out.at(k));
  EXPECT_TRUE(differs);
}

TEST(AnnotateCorrupt, BoundariesShiftByTenStepsKeepingOrderAndCoverage) {
  const AnnotationFile in = sample_file();
  CorruptOptions o;
  o.boundary_fraction = 0.5;
  o.seed = 3;
  CorruptStats st;
  const AnnotationFile out = corrupt_annotations(in, o, &st);
  EXPECT_EQ(st.boundaries, 30);  // 10 x 2 + 10 x 1 internal boundaries
  EXPECT_EQ(st.boundaries_shifted, 15);
  int shifted = 0;
  for (const auto& [k, a] : out) {
    const auto& orig = in.at(k);
    EXPECT_DOUBLE_EQ(a.skills.front().start, 0.0);
    EXPECT_DOUBLE_EQ(a.skills.back().end, orig.skills.back().end);
    for (size_t i = 0; i < a.skills.size(); ++i) {
      EXPECT_LT(a.skills[i].start, a.skills[i].end);
      EXPECT_EQ(a.skills[i].description, orig.skills[i].description);
      if (i + 1 < a.skills.size()) {
        EXPECT_DOUBLE_EQ(a.skills[i].end, a.skills[i + 1].start);
        const double d = a.skills[i].end - orig.skills[i].end;
        if (d != 0) {
          EXPECT_NEAR(std::fabs(d), 0.5, 1e-9);  // 10 steps at 20 Hz
          ++shifted;
        }
      }
    }
  }
  EXPECT_EQ(shifted, 15);
  o.boundary_fraction = 0;
  const AnnotationFile same = corrupt_annotations(in, o);
  for (const auto& [k, a] : same) EXPECT_EQ(annotation_to_json(a), annotation_to_json(in.at(k)));
  o.label_fraction = 1.5;
  EXPECT_THROW(corrupt_annotations(in, o), AnnotateError);
}

TEST(AnnotateCheck, FindsMissingDemosBadCoverageAndInconsistentTasks) {
  AnnotationFile f = sample_file();
  std::vector<DemoInfo> demos;
  for (int i = 0; i < 3; ++i) {
    DemoInfo d;
    d.key = "task_a/demo_" + std::to_string(i);
    d.task = "put the bowl on the plate";
    d.length = 150;  // 7.5 s at 20 Hz
    d.control_freq = 20;
    demos.push_back(d);
  }
  EXPECT_TRUE(check_annotations(f, demos).empty());
  demos[2].length = 170;  // 8.5 s: the annotation stops short
  f["task_a/demo_1"].skills[1].description = "grasp bowl";
  DemoInfo missing = demos[0];
  missing.key = "task_a/demo_99";
  demos.push_back(missing);
  const auto p = check_annotations(f, demos);
  EXPECT_TRUE(any_contains(p, "task_a/demo_99: not annotated"));
  EXPECT_TRUE(any_contains(p, "task_a/demo_2: the last skill ends at 7.5"));
  EXPECT_TRUE(any_contains(p, "task_a/demo_1: its skills differ from those of task_a/demo_0"));
  EXPECT_EQ(p.size(), 3u);
}

}  // namespace
}  // namespace smodp::annotate
