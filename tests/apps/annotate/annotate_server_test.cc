// End-to-end annotation of small HDF5 fixtures through a fake VLM server that checks every
// request and answers from recorded responses (good, malformed, HTTP errors, timeouts).
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>

#include "fixture.h"
#include "smodp/annotate/annotate.h"
#if SMODP_TEST_WITH_TRAINER
#include "smodp/trainer/annotations.h"
#endif

namespace smodp::annotate {
namespace {

namespace fs = std::filesystem;
using annotate_test::FakeVlm;
using nlohmann::json;

const std::string kBowlTask = "put the bowl on the plate";
const std::string kDrawerTask = "open the top drawer";
const std::vector<std::string> kBowlSkills = {"approach akita black bowl 1",
                                              "pick up akita black bowl 1",
                                              "place akita black bowl 1 on plate 1"};
const std::vector<std::string> kDrawerSkills = {"approach top drawer", "open top drawer"};

// An answer as a model writes it: the explanation block, then the JSON.
std::string answer(const std::vector<std::string>& skills, const std::vector<double>& bounds,
                   const std::string& before = "", const std::string& after = "") {
  json d = json::array();
  for (size_t i = 0; i < skills.size(); ++i)
    d.push_back({{"skill_number", i + 1},
                 {"temporal_boundary", {bounds[i], bounds[i + 1]}},
                 {"description", skills[i]}});
  const json j = {{"task_skill_count", skills.size()}, {"skill_details", d}};
  return "<ANSWER> The robot moves to the object, then acts on it. </ANSWER>\n" + before +
         j.dump(4) + after;
}

// The responses as a vector, not a json: `json x = {one}` is the array [one] with GCC but a copy
// of `one` with clang, so a rule with one recorded response broke the clang (sanitizer) build.
json rule(const std::string& task, int stage, const std::string& duration, int frames,
          const std::vector<json>& responses, const std::vector<std::string>& skills = {}) {
  json list = json::array();
  for (const auto& r : responses) list.push_back(r);
  json r = {{"task", task},     {"stage", stage},    {"duration", duration},
            {"frames", frames}, {"responses", list}, {"skills", skills}};
  return r;
}
json content(const std::string& text) {
  return {{"content", text}};
}

class AnnotateServer : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() /
           ("smodp_annot_" +
            std::string(::testing::UnitTest::GetInstance()->current_test_info()->name()));
    fs::remove_all(dir_);
    fs::create_directories(dir_ / "data");
    annotate_test::FixtureFile bowl;
    bowl.path = (dir_ / "data" / "put_bowl.hdf5").string();
    bowl.instruction = kBowlTask;
    bowl.lengths = {150, 160, 140};  // 7.5 s, 8.0 s, 7.0 s at 20 Hz
    bowl.bddl =
        "(define (problem fixture)\n  (:objects\n    akita_black_bowl_1 - akita_black_bowl\n"
        "    plate_1 - plate\n  )\n)";
    annotate_test::write_fixture(bowl);
    annotate_test::FixtureFile drawer;
    drawer.path = (dir_ / "data" / "open_drawer.hdf5").string();
    drawer.instruction = kDrawerTask;
    drawer.lengths = {100, 111};  // 5.0 s, 5.55 s -> 5.5 s
    drawer.control_freq = 0;      // not stated: the default 20 Hz
    annotate_test::write_fixture(drawer);
    bowl_ = bowl.path;
    drawer_ = drawer.path;
    std::ofstream(dir_ / "objects.json") << json({{kDrawerTask, {"wooden cabinet", "top drawer"}}});
  }
  void TearDown() override { fs::remove_all(dir_); }

  AnnotateOptions options(const FakeVlm& vlm, std::vector<std::string> data) {
    AnnotateOptions o;
    o.data = std::move(data);
    o.endpoint = vlm.endpoint();
    o.model = "Qwen/Qwen3-VL-8B-Instruct";
    o.objects_path = (dir_ / "objects.json").string();
    o.out_path = (dir_ / "annotations.json").string();
    o.report_path = (dir_ / "report.json").string();
    o.backoff_s = 0.05;
    o.timeout_s = 10;
    o.verbose = false;
    return o;
  }
  static std::string scenario(const json& rules) {
    return json({{"model", "Qwen/Qwen3-VL-8B-Instruct"}, {"rules", rules}}).dump();
  }
  static std::vector<json> requests(const FakeVlm& vlm) {
    std::vector<json> out;
    for (const auto& line : vlm.log_lines()) {
      out.push_back(json::parse(line));
      EXPECT_TRUE(out.back()["shape_errors"].empty()) << line.substr(0, 400);
    }
    return out;
  }
  static const DemoOutcome& outcome(const AnnotateResult& r, const std::string& key) {
    for (const auto& o : r.demos)
      if (o.key == key) return o;
    throw std::runtime_error("no outcome for " + key);
  }
  static std::string joined(const std::vector<std::string>& v) {
    std::string s;
    for (const auto& x : v) s += x + "\n";
    return s;
  }

  fs::path dir_;
  std::string bowl_, drawer_;
};

TEST_F(AnnotateServer, TwoStagesReproduceTheRecordedSegments) {
  const json rules = {
      rule(kBowlTask, 1, "7.5", 30, {content(answer(kBowlSkills, {0, 2.5, 4, 7.5}))}),
      rule(kBowlTask, 2, "8.0", 32,
           {content(answer(kBowlSkills, {0, 3, 4.5, 8}, "```json\n", "\n```\nDone."))},
           kBowlSkills),
      rule(kBowlTask, 2, "7.0", 28,
           {content("<think>Frames 1-10 show the approach.</think>" +
                    answer(kBowlSkills, {0, 2, 3.5, 7}))},
           kBowlSkills),
      rule(kDrawerTask, 1, "5.0", 20, {content(answer(kDrawerSkills, {0, 2, 5}))}),
      rule(kDrawerTask, 2, "5.5", 23, {content(answer(kDrawerSkills, {0, 2.5, 5.5}))},
           kDrawerSkills)};
  FakeVlm vlm(scenario(rules), dir_.string());
  AnnotateOptions o = options(vlm, {(dir_ / "data").string()});
  const AnnotateResult r = annotate(o);
  EXPECT_EQ(r.ok, 5);
  EXPECT_EQ(r.failed + r.skipped + r.resumed, 0);

  const AnnotationFile f = read_annotation_file(o.out_path);
  ASSERT_EQ(f.size(), 5u);
  const auto expect = [&](const std::string& key, const std::vector<std::string>& skills,
                          const std::vector<double>& b) {
    const SkillAnnotation& a = f.at(key);
    ASSERT_EQ(a.task_skill_count, static_cast<int>(skills.size())) << key;
    ASSERT_EQ(a.skills.size(), skills.size()) << key;
    for (size_t i = 0; i < skills.size(); ++i) {
      EXPECT_EQ(a.skills[i].number, static_cast<int>(i + 1));
      EXPECT_EQ(a.skills[i].description, skills[i]) << key;
      EXPECT_DOUBLE_EQ(a.skills[i].start, b[i]) << key;
      EXPECT_DOUBLE_EQ(a.skills[i].end, b[i + 1]) << key;
    }
  };
  expect("put_bowl/demo_0", kBowlSkills, {0, 2.5, 4, 7.5});
  expect("put_bowl/demo_1", kBowlSkills, {0, 3, 4.5, 8});
  expect("put_bowl/demo_2", kBowlSkills, {0, 2, 3.5, 7});
  expect("open_drawer/demo_0", kDrawerSkills, {0, 2, 5});
  expect("open_drawer/demo_1", kDrawerSkills, {0, 2.5, 5.5});

  const auto reqs = requests(vlm);
  ASSERT_EQ(reqs.size(), 5u);
  // Stage 2 of a task is only asked once its discovery answered.
  for (const std::string& task : {kBowlTask, kDrawerTask}) {
    int first_stage2 = -1, stage1 = -1;
    for (size_t i = 0; i < reqs.size(); ++i) {
      if (reqs[i]["task"] != task) continue;
      if (reqs[i]["stage"] == 1)
        stage1 = static_cast<int>(i);
      else if (first_stage2 < 0)
        first_stage2 = static_cast<int>(i);
    }
    EXPECT_GE(stage1, 0);
    EXPECT_GT(first_stage2, stage1);
  }
  for (const json& q : reqs) {
    const std::string prompt = q["prompt"];
    EXPECT_EQ(q["messages"], 2);
    EXPECT_EQ(q["image_type"], "image/jpeg");
    if (q["task"] == kBowlTask)  // objects from the file's BDDL problem
      EXPECT_NE(prompt.find("Objects in the scene: akita black bowl 1, plate 1\n"),
                std::string::npos);
    else  // objects from --objects
      EXPECT_NE(prompt.find("Objects in the scene: wooden cabinet, top drawer\n"),
                std::string::npos);
    EXPECT_NE(prompt.find("one every 0.25 seconds"), std::string::npos);
  }

  const json report = json::parse(std::ifstream(o.report_path));
  EXPECT_EQ(report["summary"]["ok"], 5);
  ASSERT_EQ(report["tasks"].size(), 2u);
  for (const json& t : report["tasks"])
    if (t["task"] == kBowlTask) {
      EXPECT_EQ(t["template_demo"], "put_bowl/demo_0");
      EXPECT_EQ(t["skills"], kBowlSkills);
    }
  // Every demo checks out against the demonstrations.
  const auto demos = list_demos(expand_demo_paths({(dir_ / "data").string()}), DemoReadOptions{});
  EXPECT_TRUE(check_annotations(f, demos).empty()) << joined(check_annotations(f, demos));

#if SMODP_TEST_WITH_TRAINER
  // The trainer reads the file and turns it into steps covering each demo.
  const auto set = trainer::AnnotationSet::load(o.out_path);
  const auto* a = set.find("put_bowl", kBowlTask, "demo_1");
  ASSERT_NE(a, nullptr);
  const auto seg = trainer::to_segments(*a, 160, 20.0, "put_bowl/demo_1");
  ASSERT_EQ(seg.size(), 3u);
  EXPECT_EQ(seg[1].start, 60);
  EXPECT_EQ(seg[1].end, 90);
  EXPECT_EQ(seg[2].end, 160);
  const auto* d = set.find("open_drawer", kDrawerTask, "demo_1");
  ASSERT_NE(d, nullptr);
  EXPECT_EQ(trainer::to_segments(*d, 111, 20.0, "open_drawer/demo_1").back().end, 111);
#endif
}

TEST_F(AnnotateServer, BadAnswersAreQuotedBackUntilOneIsValid) {
  std::string overlapping = answer(kBowlSkills, {0, 2.5, 4, 7.5});
  overlapping.replace(overlapping.find("2.5"), 3, "3.0");  // skill 1 ends after 2 starts
  std::string gapped = answer(kBowlSkills, {0, 2.5, 4, 7.5});
  gapped.replace(gapped.rfind("4.0"), 3, "4.5");  // skill 3 starts after 2 ends
  std::string wrong_count = answer(kBowlSkills, {0, 2.5, 4, 7.5});
  wrong_count.replace(wrong_count.find("\"task_skill_count\": 3"), 21, "\"task_skill_count\": 2");
  const std::vector<json> stage1 = {
      content("<ANSWER> The robot reaches the bowl and lifts it. </ANSWER>"), content(wrong_count),
      content(overlapping), content(gapped), content(answer(kBowlSkills, {0, 2.5, 4, 7.5}))};
  std::vector<std::string> changed = kBowlSkills;
  changed[1] = "grasp the bowl";
  const json rules = {
      rule(kBowlTask, 1, "7.5", 30, stage1),
      rule(kBowlTask, 2, "8.0", 32,
           {content(answer(changed, {0, 3, 4.5, 8})), content(answer(kBowlSkills, {0, 3, 4.5, 8}))},
           kBowlSkills),
      rule(kBowlTask, 2, "7.0", 28,
           {{{"status", 500}, {"body", "CUDA out of memory"}},
            content(answer(kBowlSkills, {0, 2, 3.5, 7}))},
           kBowlSkills)};
  FakeVlm vlm(scenario(rules), dir_.string());
  AnnotateOptions o = options(vlm, {bowl_});
  o.retries = 4;
  const AnnotateResult r = annotate(o);
  ASSERT_EQ(r.ok, 3) << joined(outcome(r, "put_bowl/demo_0").problems);
  const DemoOutcome& d0 = outcome(r, "put_bowl/demo_0");
  EXPECT_EQ(d0.answers, 5);
  EXPECT_EQ(d0.requests, 5);
  EXPECT_EQ(outcome(r, "put_bowl/demo_1").answers, 2);
  EXPECT_EQ(outcome(r, "put_bowl/demo_2").requests, 2);
  EXPECT_EQ(outcome(r, "put_bowl/demo_2").answers, 1);

  std::vector<std::string> retry_texts;
  for (const json& q : requests(vlm)) {
    if (q.contains("retry_text")) {
      retry_texts.push_back(q["retry_text"]);
      EXPECT_EQ(q["messages"], 2 + 2 * q["attempt"].get<int>());  // whole conversation resent
    }
  }
  const std::string all = joined(retry_texts);
  EXPECT_NE(all.find("no JSON object was found after the <ANSWER> marker"), std::string::npos)
      << all;
  EXPECT_NE(all.find("task_skill_count is 2 but skill_details has 3 entries"), std::string::npos);
  EXPECT_NE(all.find("skills 1 and 2 overlap"), std::string::npos);
  EXPECT_NE(all.find("gap between skills 2 and 3"), std::string::npos);
  EXPECT_NE(all.find("\"grasp the bowl\" but the given skill 2 is \"pick up akita black bowl 1\""),
            std::string::npos);
  // The stage-2 answer is stored with the template's descriptions.
  EXPECT_EQ(read_annotation_file(o.out_path).at("put_bowl/demo_1").skills[1].description,
            kBowlSkills[1]);
}

TEST_F(AnnotateServer, ExhaustedRetriesFailClearlyAndAResumeSendsOnlyWhatIsMissing) {
  std::string gapped = answer(kBowlSkills, {0, 3, 4.5, 8});
  gapped.replace(gapped.rfind("4.5"), 3, "5.0");
  json rules = {
      rule(kBowlTask, 1, "7.5", 30, {content(answer(kBowlSkills, {0, 2.5, 4, 7.5}))}),
      rule(kBowlTask, 2, "8.0", 32, {content(gapped)}, kBowlSkills),
      rule(kBowlTask, 2, "7.0", 28, {content(answer(kBowlSkills, {0, 2, 3.5, 7}))}, kBowlSkills)};
  AnnotateOptions o;
  {
    FakeVlm vlm(scenario(rules), dir_.string());
    o = options(vlm, {bowl_});
    o.retries = 2;
    const AnnotateResult r = annotate(o);
    EXPECT_EQ(r.ok, 2);
    EXPECT_EQ(r.failed, 1);
    const DemoOutcome& bad = outcome(r, "put_bowl/demo_1");
    EXPECT_EQ(bad.status, "failed");
    EXPECT_EQ(bad.answers, 3);
    EXPECT_NE(bad.error.find("no valid answer in 3 answers"), std::string::npos) << bad.error;
    EXPECT_NE(bad.error.find("gap between skills 2 and 3"), std::string::npos) << bad.error;
    const json report = json::parse(std::ifstream(o.report_path));
    EXPECT_EQ(report["summary"]["failed"], 1);
    EXPECT_FALSE(read_annotation_file(o.out_path).count("put_bowl/demo_1"));
  }
  rules[1]["responses"] = json::array({content(answer(kBowlSkills, {0, 3, 4.5, 8}))});
  FakeVlm vlm(scenario(rules), dir_.string());
  o.endpoint = vlm.endpoint();
  const AnnotateResult r = annotate(o);
  EXPECT_EQ(r.resumed, 2);
  EXPECT_EQ(r.ok, 1);
  const auto reqs = requests(vlm);
  ASSERT_EQ(reqs.size(), 1u);  // only the missing demo, against the stored template
  EXPECT_EQ(reqs[0]["stage"], 2);
  EXPECT_EQ(reqs[0]["duration"], "8.0");
  EXPECT_EQ(read_annotation_file(o.out_path).size(), 3u);
}

TEST_F(AnnotateServer, FailedDiscoverySkipsTheRestOfTheTask) {
  const json rules =
      json::array({rule(kDrawerTask, 1, "5.0", 20, {content("I cannot see a drawer.")})});
  FakeVlm vlm(scenario(rules), dir_.string());
  AnnotateOptions o = options(vlm, {drawer_});
  o.retries = 1;
  const AnnotateResult r = annotate(o);
  EXPECT_EQ(r.failed, 1);
  EXPECT_EQ(r.skipped, 1);
  EXPECT_EQ(outcome(r, "open_drawer/demo_1").status, "skipped");
  EXPECT_NE(outcome(r, "open_drawer/demo_1").error.find("discovery on open_drawer/demo_0 failed"),
            std::string::npos);
  EXPECT_EQ(requests(vlm).size(), 2u);
  EXPECT_FALSE(fs::exists(o.out_path));  // nothing guessed
}

TEST_F(AnnotateServer, TimeoutsAndServerErrorsRetryButClientErrorsDoNot) {
  const json rules = {
      rule(kBowlTask, 1, "7.5", 30,
           {{{"delay", 1.5}, {"content", answer(kBowlSkills, {0, 2.5, 4, 7.5})}},
            {{"status", 503}, {"body", "busy"}},
            content(answer(kBowlSkills, {0, 2.5, 4, 7.5}))}),
      rule(kBowlTask, 2, "8.0", 32, {{{"status", 400}, {"body", "unknown model"}}}, kBowlSkills),
      rule(kBowlTask, 2, "7.0", 28, {content(answer(kBowlSkills, {0, 2, 3.5, 7}))}, kBowlSkills)};
  FakeVlm vlm(scenario(rules), dir_.string());
  AnnotateOptions o = options(vlm, {bowl_});
  o.timeout_s = 0.5;
  o.concurrency = 1;
  const AnnotateResult r = annotate(o);
  const DemoOutcome& d0 = outcome(r, "put_bowl/demo_0");
  EXPECT_EQ(d0.status, "ok") << d0.error;
  EXPECT_EQ(d0.requests, 3);
  EXPECT_EQ(d0.answers, 1);
  ASSERT_EQ(d0.problems.size(), 2u);
  EXPECT_NE(d0.problems[0].find("timeout"), std::string::npos) << d0.problems[0];
  EXPECT_NE(d0.problems[1].find("HTTP 503"), std::string::npos) << d0.problems[1];
  const DemoOutcome& d1 = outcome(r, "put_bowl/demo_1");
  EXPECT_EQ(d1.status, "failed");
  EXPECT_EQ(d1.requests, 1);
  EXPECT_NE(d1.error.find("HTTP 400: unknown model"), std::string::npos) << d1.error;
  EXPECT_EQ(outcome(r, "put_bowl/demo_2").status, "ok");
}

TEST_F(AnnotateServer, PngFramesAndEveryLambdaThFrame) {
  const json rules = {rule(kDrawerTask, 1, "5.0", 10, {content(answer(kDrawerSkills, {0, 2, 5}))}),
                      rule(kDrawerTask, 2, "5.5", 12,
                           {content(answer(kDrawerSkills, {0, 2.5, 5.5}))}, kDrawerSkills)};
  FakeVlm vlm(scenario(rules), dir_.string());
  AnnotateOptions o = options(vlm, {drawer_});
  o.image_format = "png";
  o.downsample = 10;  // 100 steps -> 10 frames, 111 -> 12
  const AnnotateResult r = annotate(o);
  EXPECT_EQ(r.ok, 2);
  for (const json& q : requests(vlm)) EXPECT_EQ(q["image_type"], "image/png;");
}

TEST_F(AnnotateServer, ReadsFramesStrided) {
  const auto demos = list_demos({bowl_}, DemoReadOptions{});
  ASSERT_EQ(demos.size(), 3u);
  EXPECT_EQ(demos[1].key, "put_bowl/demo_1");
  EXPECT_EQ(demos[1].length, 160);
  EXPECT_EQ(demos[1].task, kBowlTask);
  EXPECT_EQ(demos[1].objects, (std::vector<std::string>{"akita black bowl 1", "plate 1"}));
  const auto frames = read_frames(demos[1], DemoReadOptions{}, 7);
  ASSERT_EQ(frames.size(), 23u);  // t = 0, 7, ..., 154
  // The fixture's pixel (t, i) of demo d is t*7 + i + d*31 (mod 256).
  EXPECT_EQ(frames[2][5], static_cast<uint8_t>(14 * 7 + 5 + 31));
  EXPECT_THROW(list_demos({(dir_ / "objects.json").string()}, DemoReadOptions{}), AnnotateError);
}

// ALOHA's layout: one episode per file, listed as demo_0 at 50 Hz, frames from cam_high
// unless another camera is named.
TEST_F(AnnotateServer, ListsAlohaEpisodes) {
  std::filesystem::create_directories(dir_ / "aloha" / "hand_over");
  const std::string ep = (dir_ / "aloha" / "hand_over" / "episode_4.hdf5").string();
  annotate_test::write_aloha_fixture({ep, "hand over the red cube", {30}, 8, 0, ""});
  ASSERT_EQ(expand_demo_paths({(dir_ / "aloha").string()}), std::vector<std::string>{ep});
  const auto demos = list_demos({ep, bowl_}, DemoReadOptions{});
  ASSERT_EQ(demos.size(), 4u);
  const DemoInfo& d = demos[0];
  EXPECT_EQ(d.key, "hand_over/episode_4");
  EXPECT_EQ(d.task, "hand over the red cube");
  EXPECT_EQ(d.length, 30);
  EXPECT_EQ(d.image_size, 8);
  EXPECT_DOUBLE_EQ(d.control_freq, 50.0);
  EXPECT_DOUBLE_EQ(demos[1].control_freq, 20.0);  // the LIBERO file beside it
  auto frames = read_frames(d, DemoReadOptions{}, 4);
  ASSERT_EQ(frames.size(), 8u);  // t = 0, 4, ..., 28
  EXPECT_EQ(frames[3][5], static_cast<uint8_t>(12 * 7 + 5));
  DemoReadOptions low;
  low.camera = "cam_low";
  const auto low_demos = list_demos({ep}, low);
  frames = read_frames(low_demos[0], low, 4);
  EXPECT_EQ(frames[3][5], static_cast<uint8_t>(12 * 7 + 5 + 100));
  low.camera = "cam_left_wrist";
  try {
    list_demos({ep}, low);
    ADD_FAILURE() << "a missing camera was accepted";
  } catch (const AnnotateError& e) {
    EXPECT_NE(std::string(e.what()).find("no observations/images/cam_left_wrist images"),
              std::string::npos)
        << e.what();
  }
}

}  // namespace
}  // namespace smodp::annotate
