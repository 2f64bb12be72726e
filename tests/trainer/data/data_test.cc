// Reading LIBERO-layout HDF5 demonstrations, and every bad-data path.
#include "smodp/trainer/data.h"

#include <gtest/gtest.h>
#include <hdf5.h>

#include <filesystem>
#include <fstream>

#include "fixture.h"
#include "smodp/models/config_json.h"
#include "smodp/trainer/annotations.h"
#include "smodp/trainer/embeddings.h"
#include "smodp/trainer/sampler.h"

namespace smodp::trainer {
namespace {

using test::FixtureOptions;

models::ModelConfig tiny() {
  return models::load_config("tiny");
}

// The message of the DataError `fn` throws ("" if it does not throw one).
template <typename Fn>
std::string error_of(Fn&& fn) {
  try {
    fn();
  } catch (const DataError& e) {
    return e.what();
  }
  return "";
}

TEST(Hdf5Demos, ReadsLiberoLayout) {
  const std::string dir = test::temp_dir("reads");
  const std::string path = dir + "/pick_cup_demo.hdf5";
  FixtureOptions o;
  o.demo_numbers = {10, 2, 0};  // numeric order, not the file's name order
  test::write_fixture(path, o);
  const auto cfg = tiny();
  const auto demos = read_demo_file(path, DataOptions{}, &cfg);
  ASSERT_EQ(demos.size(), 3u);
  EXPECT_EQ(demos[0].name, "demo_0");
  EXPECT_EQ(demos[1].name, "demo_2");
  EXPECT_EQ(demos[2].name, "demo_10");
  const Demo& d = demos[1];
  EXPECT_EQ(d.key(), "pick_cup_demo/demo_2");
  EXPECT_EQ(d.instruction, o.instruction);
  EXPECT_DOUBLE_EQ(d.control_freq, 20.0);
  EXPECT_EQ(d.length, 20);
  EXPECT_EQ(d.image_size, 64);
  EXPECT_EQ(d.n_views(), 2);
  ASSERT_EQ(d.proprio_dim, 9);  // joint_states (7) + gripper_states (2)
  ASSERT_EQ(d.action_dim, 7);
  for (int t : {0, 7, 19}) {
    for (int j = 0; j < 7; ++j) {
      EXPECT_FLOAT_EQ(d.actions[t * 7 + j], test::fixture_action(2, t, j));
      EXPECT_FLOAT_EQ(d.proprio[t * 9 + j], test::fixture_joint(2, t, j));
    }
    EXPECT_FLOAT_EQ(d.proprio[t * 9 + 7], test::fixture_gripper(2, t, 0));
    EXPECT_FLOAT_EQ(d.proprio[t * 9 + 8], test::fixture_gripper(2, t, 1));
    for (int v = 0; v < 2; ++v)
      for (int y : {0, 31, 63})
        for (int x : {0, 17, 63})
          for (int c = 0; c < 3; ++c)
            ASSERT_EQ(d.image(v, t)[(y * 64 + x) * 3 + c], test::fixture_pixel(2, v, t, y, x, c));
  }
}

TEST(Hdf5Demos, InstructionAttributeAndControlFrequency) {
  const std::string dir = test::temp_dir("attrs");
  FixtureOptions o;
  o.problem_info = false;
  o.control_freq = 0;  // no env_args
  o.demos = 1;
  test::write_fixture(dir + "/a.hdf5", o);
  auto demos = read_demo_file(dir + "/a.hdf5", DataOptions{});
  EXPECT_EQ(demos[0].instruction, o.instruction);
  EXPECT_DOUBLE_EQ(demos[0].control_freq, kDefaultControlFreq);
  DataOptions opts;
  opts.default_control_freq = 15;
  EXPECT_DOUBLE_EQ(read_demo_file(dir + "/a.hdf5", opts)[0].control_freq, 15.0);

  o.control_freq = 10;
  test::write_fixture(dir + "/b.hdf5", o);
  EXPECT_DOUBLE_EQ(read_demo_file(dir + "/b.hdf5", DataOptions{})[0].control_freq, 10.0);
  opts.control_freq_override = 30;
  EXPECT_DOUBLE_EQ(read_demo_file(dir + "/b.hdf5", opts)[0].control_freq, 30.0);
}

TEST(Hdf5Demos, ConfigurableKeys) {
  const std::string dir = test::temp_dir("keys");
  FixtureOptions o;
  o.demos = 1;
  test::write_fixture(dir + "/a.hdf5", o);
  DataOptions opts;
  opts.view_keys = {"eye_in_hand_rgb"};
  opts.proprio_keys = {"ee_states", "gripper_states"};
  const auto d = read_demo_file(dir + "/a.hdf5", opts)[0];
  ASSERT_EQ(d.n_views(), 1);
  EXPECT_EQ(d.image(0, 3)[5], test::fixture_pixel(0, 1, 3, 0, 1, 2));
  ASSERT_EQ(d.proprio_dim, 8);
  EXPECT_FLOAT_EQ(d.proprio[2 * 8 + 1], 0.5f - 0.02f);
  // The tiny config has two views and 9 proprio values: this data does not fit it.
  const auto cfg = tiny();
  EXPECT_NE(error_of([&] { read_demo_file(dir + "/a.hdf5", opts, &cfg); }).find("proprio_dim"),
            std::string::npos);
}

TEST(Hdf5Demos, ExpandsDirectoriesSorted) {
  const std::string dir = test::temp_dir("expand");
  FixtureOptions o;
  o.demos = 1;
  for (const char* n : {"c.hdf5", "a.hdf5", "b.h5"}) test::write_fixture(dir + "/" + n, o);
  std::ofstream(dir + "/notes.txt") << "not data";
  const auto files = expand_data_paths({dir});
  ASSERT_EQ(files.size(), 3u);
  EXPECT_EQ(std::filesystem::path(files[0]).filename(), "a.hdf5");
  EXPECT_EQ(std::filesystem::path(files[1]).filename(), "b.h5");
  EXPECT_EQ(std::filesystem::path(files[2]).filename(), "c.hdf5");
  EXPECT_EQ(expand_data_paths({dir + "/c.hdf5", dir + "/a.hdf5"}).size(), 2u);
  EXPECT_NE(error_of([&] { expand_data_paths({dir + "/missing.hdf5"}); }).find("missing.hdf5"),
            std::string::npos);
  const std::string empty = test::temp_dir("expand_empty");
  EXPECT_NE(error_of([&] { expand_data_paths({empty}); }).find("no *.hdf5"), std::string::npos);
}

// Each breakage gives an error naming the file, the demo where it applies, and the problem.
TEST(Hdf5Demos, BadDataNamesFileDemoAndProblem) {
  const std::string dir = test::temp_dir("bad");
  const auto cfg = tiny();
  struct Case {
    const char* name;
    FixtureOptions opts;
    const char* expect;
  };
  std::vector<Case> cases;
  {
    FixtureOptions o;
    o.drop_key = "obs/eye_in_hand_rgb";
    cases.push_back({"no_camera", o, "missing dataset 'obs/eye_in_hand_rgb'"});
  }
  {
    FixtureOptions o;
    o.drop_key = "actions";
    cases.push_back({"no_actions", o, "missing dataset 'actions'"});
  }
  {
    FixtureOptions o;
    o.drop_key = "obs/gripper_states";
    cases.push_back({"no_gripper", o, "missing dataset 'obs/gripper_states'"});
  }
  {
    FixtureOptions o;
    o.nan_action_step = 5;
    cases.push_back({"nan", o, "'actions' has a non-finite value at step 5, column 3"});
  }
  {
    FixtureOptions o;
    o.image_size = 32;
    cases.push_back({"size", o, "32x32 images but the config's image_size is 64"});
  }
  {
    FixtureOptions o;
    o.short_key_steps = 12;
    cases.push_back({"short", o, "'obs/joint_states' has 12 steps but actions has 20"});
  }
  for (const auto& c : cases) {
    const std::string path = dir + "/" + c.name + ".hdf5";
    test::write_fixture(path, c.opts);
    const std::string msg = error_of([&] { read_demo_file(path, DataOptions{}, &cfg); });
    EXPECT_NE(msg.find(path + ":demo_0"), std::string::npos) << c.name << ": " << msg;
    EXPECT_NE(msg.find(c.expect), std::string::npos) << c.name << ": " << msg;
  }
}

TEST(Hdf5Demos, TruncatedOrForeignFiles) {
  const std::string dir = test::temp_dir("truncated");
  const std::string good = dir + "/good.hdf5";
  test::write_fixture(good);
  const auto size = std::filesystem::file_size(good);
  for (double frac : {0.5, 0.9, 0.999}) {
    const std::string cut = dir + "/cut.hdf5";
    std::filesystem::copy_file(good, cut, std::filesystem::copy_options::overwrite_existing);
    std::filesystem::resize_file(cut, static_cast<uintmax_t>(size * frac));
    const std::string msg = error_of([&] { read_demo_file(cut, DataOptions{}); });
    EXPECT_NE(msg.find(cut), std::string::npos) << frac << ": " << msg;
  }
  std::ofstream(dir + "/text.hdf5") << "this is not HDF5";
  EXPECT_NE(
      error_of([&] { read_demo_file(dir + "/text.hdf5", DataOptions{}); }).find("not an HDF5 file"),
      std::string::npos);
}

TEST(Hdf5Demos, MissingInstructionGroupOrDemos) {
  const std::string dir = test::temp_dir("noinstr");
  FixtureOptions o;
  o.has_instruction = false;
  test::write_fixture(dir + "/noinstr.hdf5", o);
  const std::string msg = error_of([&] { read_demo_file(dir + "/noinstr.hdf5", DataOptions{}); });
  EXPECT_NE(msg.find("noinstr.hdf5:demo_0"), std::string::npos) << msg;
  EXPECT_NE(msg.find("no language instruction"), std::string::npos) << msg;

  hid_t f = H5Fcreate((dir + "/nodata.hdf5").c_str(), H5F_ACC_TRUNC, H5P_DEFAULT, H5P_DEFAULT);
  H5Fclose(f);
  EXPECT_NE(error_of([&] {
              read_demo_file(dir + "/nodata.hdf5", DataOptions{});
            }).find("neither LIBERO's layout (group 'data')"),
            std::string::npos);
  f = H5Fcreate((dir + "/nodemos.hdf5").c_str(), H5F_ACC_TRUNC, H5P_DEFAULT, H5P_DEFAULT);
  H5Gclose(H5Gcreate2(f, "data", H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT));
  H5Fclose(f);
  EXPECT_NE(error_of([&] {
              read_demo_file(dir + "/nodemos.hdf5", DataOptions{});
            }).find("no demo_<i> groups"),
            std::string::npos);
}

// ALOHA's layout: one episode per file in a folder per task (found one level below a --data
// directory), keyed "<folder>/episode_<i>", four cameras, qpos as proprio, 50 Hz; the `aloha`
// config takes it as it is.
TEST(Hdf5Demos, ReadsAlohaEpisodes) {
  const std::string dir = test::temp_dir("aloha");
  std::filesystem::create_directories(dir + "/hand_over");
  FixtureOptions o;
  o.steps = 12;
  for (int e : {0, 1})
    test::write_aloha_fixture(dir + "/hand_over/episode_" + std::to_string(e) + ".hdf5", e, o);
  const auto cfg = models::load_config("aloha");
  const auto demos = read_demos(expand_data_paths({dir}), DataOptions{}, &cfg);
  ASSERT_EQ(demos.size(), 2u);
  const Demo& d = demos[1];
  EXPECT_EQ(d.layout, DataLayout::kAloha);
  EXPECT_EQ(d.key(), "hand_over/episode_1");
  EXPECT_EQ(d.index, 1);
  EXPECT_EQ(d.instruction, o.instruction);
  EXPECT_DOUBLE_EQ(d.control_freq, kAlohaControlFreq);
  ASSERT_EQ(d.length, 12);
  ASSERT_EQ(d.n_views(), 4);
  ASSERT_EQ(d.proprio_dim, 14);
  ASSERT_EQ(d.action_dim, 14);
  for (int t : {0, 5, 11}) {
    for (int j = 0; j < 14; ++j) {
      EXPECT_FLOAT_EQ(d.proprio[t * 14 + j], test::fixture_joint(1, t, j));
      EXPECT_FLOAT_EQ(d.actions[t * 14 + j], test::fixture_action(1, t, j));
    }
    for (int v = 0; v < 4; ++v)
      for (int c = 0; c < 3; ++c)
        ASSERT_EQ(d.image(v, t)[(7 * 64 + 9) * 3 + c], test::fixture_pixel(1, v, t, 7, 9, c));
  }
  // Cameras and proprio keys can be chosen as for LIBERO, relative to observations/.
  DataOptions opts;
  opts.view_keys = {"cam_left_wrist"};
  opts.proprio_keys = {"qpos", "qvel"};
  const Demo one = read_demo_file(dir + "/hand_over/episode_0.hdf5", opts)[0];
  ASSERT_EQ(one.n_views(), 1);
  EXPECT_EQ(one.image(0, 2)[0], test::fixture_pixel(0, 2, 2, 0, 0, 0));
  EXPECT_EQ(one.proprio_dim, 28);
  // LIBERO files and ALOHA files are told apart per file.
  test::write_fixture(dir + "/libero.hdf5");
  const auto mixed = read_demos(expand_data_paths({dir}), DataOptions{});
  ASSERT_EQ(mixed.size(), 5u);
  EXPECT_EQ(mixed[2].layout, DataLayout::kLibero);
  EXPECT_EQ(mixed[2].n_views(), 2);
}

TEST(Hdf5Demos, BrokenAlohaEpisodesSayWhat) {
  const std::string dir = test::temp_dir("aloha_bad");
  FixtureOptions o;
  o.steps = 8;
  auto msg = [&](const FixtureOptions& f) {
    test::write_aloha_fixture(dir + "/ep.hdf5", 0, f);
    return error_of([&] { read_demo_file(dir + "/ep.hdf5", DataOptions{}); });
  };
  FixtureOptions no_instr = o;
  no_instr.has_instruction = false;
  EXPECT_NE(msg(no_instr).find("language_instruction attribute on the file's root"),
            std::string::npos);
  FixtureOptions no_cam = o;
  no_cam.drop_key = "observations/images/cam_low";
  EXPECT_NE(msg(no_cam).find("missing dataset 'observations/images/cam_low'"), std::string::npos);
  FixtureOptions no_qpos = o;
  no_qpos.drop_key = "observations/qpos";
  EXPECT_NE(msg(no_qpos).find("missing dataset 'observations/qpos'"), std::string::npos);
  FixtureOptions nan = o;
  nan.nan_action_step = 3;
  EXPECT_NE(msg(nan).find("'action' has a non-finite value at step 3"), std::string::npos);
  // Without /action it is no layout at all; skipped with --skip-bad-demos.
  FixtureOptions no_action = o;
  no_action.drop_key = "action";
  EXPECT_NE(msg(no_action).find("nor ALOHA's"), std::string::npos);
  DataOptions skip;
  skip.skip_bad_demos = true;
  std::vector<std::string> skipped;
  test::write_aloha_fixture(dir + "/ep.hdf5", 0, nan);
  EXPECT_THROW(read_demo_file(dir + "/ep.hdf5", skip, nullptr, &skipped), DataError);
  ASSERT_EQ(skipped.size(), 1u);
  EXPECT_NE(skipped[0].find("non-finite"), std::string::npos);
}

TEST(Hdf5Demos, CameraCountMustFitConfig) {
  const std::string dir = test::temp_dir("views");
  test::write_fixture(dir + "/ok.hdf5");
  const auto cfg = tiny();
  DataOptions three;
  three.view_keys = {"agentview_rgb", "eye_in_hand_rgb", "agentview_rgb"};
  EXPECT_NE(error_of([&] { read_demo_file(dir + "/ok.hdf5", three, &cfg); }).find("3 camera keys"),
            std::string::npos);
}

// --skip-bad-demos: a broken demo, a file that is not HDF5 and a demo without annotation are
// each left out with their error; without the option the first of them stops the reader.
TEST(Hdf5Demos, SkipBadDemosLeavesThemOutWithTheirErrors) {
  const std::string dir = test::temp_dir("skip");
  test::write_fixture(dir + "/good.hdf5");
  FixtureOptions nan;
  nan.nan_action_step = 4;
  test::write_fixture(dir + "/nan.hdf5", nan);
  std::ofstream(dir + "/text.hdf5") << "not hdf5";
  const auto cfg = tiny();
  const auto files = expand_data_paths({dir});
  // good.hdf5 reads; the first error is nan.hdf5's demo_0.
  EXPECT_NE(error_of([&] { read_demos(files, DataOptions{}, &cfg); }).find("nan.hdf5:demo_0"),
            std::string::npos);
  DataOptions skip;
  skip.skip_bad_demos = true;
  std::vector<std::string> skipped;
  std::vector<Demo> demos = read_demos(files, skip, &cfg, &skipped);
  ASSERT_EQ(demos.size(), 5u);  // 3 from good.hdf5, demos 1 and 2 of nan.hdf5
  ASSERT_EQ(skipped.size(), 2u);
  EXPECT_NE(skipped[0].find("nan.hdf5:demo_0"), std::string::npos) << skipped[0];
  EXPECT_NE(skipped[0].find("non-finite value at step 4"), std::string::npos) << skipped[0];
  EXPECT_NE(skipped[1].find("text.hdf5: not an HDF5 file"), std::string::npos) << skipped[1];
  // Annotations for good.hdf5 only: nan.hdf5's two readable demos have none.
  const auto ann = AnnotationSet::parse(test::fixture_annotations("good"), "ann.json");
  const EmbeddingTable emb(cfg.text_dim);
  EXPECT_THROW(build_training_set(demos, ann, emb), AnnotationError);
  const TrainingSet set = build_training_set(demos, ann, emb, kDefaultEndToleranceS, &skipped);
  EXPECT_EQ(set.demos.size(), 3u);
  EXPECT_EQ(set.segments.size(), 3u);
  EXPECT_EQ(set.step_label.size(), 3u);
  ASSERT_EQ(skipped.size(), 4u);
  EXPECT_NE(skipped[2].find("no annotation for " + dir + "/nan.hdf5:demo_1"), std::string::npos)
      << skipped[2];
}

}  // namespace
}  // namespace smodp::trainer
