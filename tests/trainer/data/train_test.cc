// The training loop end to end with the real TrainModel: outputs, freezing, the time limit,
// and a real `smodp train` subprocess killed with SIGKILL and resumed.
#include "smodp/trainer/train.h"

#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <filesystem>
#include <fstream>
#include <random>
#include <sstream>
#include <thread>

#include "common/command.h"
#include "fixture.h"
#include "smodp/models/checkpoint.h"
#include "smodp/models/config_json.h"
#include "smodp/trainer/sampler.h"
#include "smodp/trainer/train_state.h"

namespace smodp::trainer {
namespace {

namespace fs = std::filesystem;

struct Data {
  std::string dir, hdf5, annotations;
};

Data make_data(const std::string& name) {
  Data d;
  d.dir = test::temp_dir(name);
  d.hdf5 = d.dir + "/stack_cups_demo.hdf5";
  test::FixtureOptions o;
  test::write_fixture(d.hdf5, o);
  d.annotations = d.dir + "/annotations.json";
  std::ofstream(d.annotations) << test::fixture_annotations("stack_cups_demo", o);
  return d;
}

TrainOptions options(const Data& d, const std::string& out) {
  TrainOptions o;
  o.config = "tiny";
  o.data = {d.dir};
  o.annotations = d.annotations;
  o.out_dir = out;
  o.steps = 6;
  o.batch = 4;
  o.lr = 1e-3;
  o.seed = 9;
  o.threads = 2;
  o.progress = false;
  return o;
}

std::string slurp(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), {});
}

// losses.csv without the wall-time column.
std::vector<std::string> loss_rows(const std::string& path) {
  std::vector<std::string> rows;
  std::istringstream in(slurp(path));
  std::string line;
  while (std::getline(in, line)) rows.push_back(line.substr(0, line.rfind(',')));
  return rows;
}

TEST(Train, WritesCheckpointsLogAndTables) {
  const Data d = make_data("train_outputs");
  const std::string out = d.dir + "/run";
  TrainOptions o = options(d, out);
  o.steps = 40;
  const TrainSummary s = train(o);
  EXPECT_TRUE(s.completed);
  EXPECT_EQ(s.end_step, 40);
  const auto cfg = models::load_config("tiny");
  EXPECT_EQ(s.total_parameters, models::parameter_count(cfg));
  EXPECT_EQ(s.trainable_parameters, s.total_parameters);

  const auto rows = loss_rows(out + "/losses.csv");
  ASSERT_EQ(rows.size(), 41u);
  EXPECT_EQ(rows[0], "step,total,diff,lb,inter,intra,lr");
  const auto log = [&] {
    std::vector<double> diff;
    std::istringstream in(slurp(out + "/losses.csv"));
    std::string line;
    std::getline(in, line);
    while (std::getline(in, line)) {
      long long k;
      double total, df;
      std::sscanf(line.c_str(), "%lld,%lf,%lf", &k, &total, &df);
      diff.push_back(df);
    }
    return diff;
  }();
  double first = 0, last = 0;
  for (int i = 0; i < 10; ++i) first += log[i], last += log[30 + i];
  EXPECT_LT(last, first) << "the diffusion loss should fall over 40 steps at lr 1e-3";

  // The exported model: EMA weights, the data's statistics, readable as a checkpoint.
  const auto model = models::read_checkpoint(out + "/" + kModelFile, &cfg);
  EXPECT_EQ(model.metadata.at("smodp.weights"), "ema");
  EXPECT_EQ(model.metadata.at("smodp.step"), "40");
  auto demos = read_demos(expand_data_paths({d.dir}), DataOptions{}, &cfg);
  const auto set =
      build_training_set(demos, AnnotationSet::load(d.annotations), EmbeddingTable(cfg.text_dim));
  const NormStats st = compute_stats(set);
  EXPECT_EQ(model.tensors.at("norm.action_min"), st.action_min);
  EXPECT_EQ(model.tensors.at("norm.proprio_mean"), st.proprio_mean);
  const auto raw = models::read_checkpoint(out + "/" + kCheckpointFile, &cfg);
  EXPECT_NE(raw.tensors.at("head.out.weight"), model.tensors.at("head.out.weight"));
  // Task and skill tables for the converter.
  EXPECT_NE(slurp(out + "/tasks.json").find("\"name\":\"stack_cups_demo\""), std::string::npos);
  EXPECT_NE(slurp(out + "/skills.json").find("\"label\":\"place red cup on plate\""),
            std::string::npos);
  EXPECT_TRUE(fs::exists(out + "/loss_curve.png"));
}

// Two steps of tiny into d.dir/base: a checkpoint to fine-tune from.
void train_base(const Data& d) {
  TrainOptions base = options(d, d.dir + "/base");
  base.steps = 2;
  train(base);
}

// Two steps from d.dir/base's checkpoint under `cfg` (saved as d.dir/<name>.json) into
// d.dir/<name>.
TrainSummary fine_tune(const Data& d, const models::ModelConfig& cfg, const std::string& name) {
  models::save_config(cfg, d.dir + "/" + name + ".json");
  TrainOptions ft = options(d, d.dir + "/" + name);
  ft.config = d.dir + "/" + name + ".json";
  ft.steps = 2;
  ft.init_from = d.dir + "/base/" + kCheckpointFile;
  return train(ft);
}

TEST(Train, FreezeExpertsKeepsEverythingButSkillAndRouter) {
  const Data d = make_data("train_freeze");
  train_base(d);
  TrainOptions ft = options(d, d.dir + "/ft");
  ft.steps = 3;
  ft.freeze = FreezeMode::kExperts;
  ft.init_from = d.dir + "/base/" + kCheckpointFile;
  const TrainSummary s = train(ft);
  EXPECT_LT(s.trainable_parameters, s.total_parameters);
  const auto cfg = models::load_config("tiny");
  const auto before = models::read_checkpoint(ft.init_from, &cfg);
  const auto after = models::read_checkpoint(d.dir + "/ft/" + kCheckpointFile, &cfg);
  for (const auto& spec : models::tensor_list(cfg)) {
    const bool same = before.tensors.at(spec.name) == after.tensors.at(spec.name);
    if (is_trainable(spec, FreezeMode::kExperts))
      EXPECT_FALSE(same) << spec.name << " should train";
    else
      EXPECT_TRUE(same) << spec.name << " should stay frozen (statistics included)";
  }
}

// Fine-tuning with other loss settings (a load-balancing variant, its weight, n_exec) starts
// from the checkpoint; a checkpoint of another network is refused before any step.
TEST(Train, InitFromAcceptsOtherLossSettingsButNotAnotherNetwork) {
  const Data d = make_data("train_init_from");
  train_base(d);
  models::ModelConfig cfg = models::load_config("tiny");
  cfg.load_balance = models::LoadBalance::kContextAndChunks;
  cfg.lambda_lb = 0.5f;
  cfg.n_exec = 2;
  EXPECT_TRUE(fine_tune(d, cfg, "loss_variant").completed);
  EXPECT_EQ(models::read_checkpoint(d.dir + "/loss_variant/" + kCheckpointFile).config.load_balance,
            models::LoadBalance::kContextAndChunks);
  cfg.router_hidden *= 2;
  try {
    fine_tune(d, cfg, "other_network");
    FAIL() << "a checkpoint of another network was accepted";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("differs from --config"), std::string::npos) << e.what();
  }
}

// goal_film may be added to a checkpoint trained without it (ctx.film starts at zero and
// trains); dropping it from a checkpoint that has it would lose weights and is refused.
TEST(Train, InitFromMayAddGoalFilmButNotDropIt) {
  const Data d = make_data("train_init_film");
  train_base(d);
  models::ModelConfig cfg = models::load_config("tiny");
  cfg.goal_film = true;
  EXPECT_TRUE(fine_tune(d, cfg, "film").completed);
  const auto before = models::read_checkpoint(d.dir + "/base/" + kCheckpointFile);
  const auto after = models::read_checkpoint(d.dir + "/film/" + kCheckpointFile);
  EXPECT_TRUE(after.config.goal_film);
  double film = 0;
  for (float x : after.tensors.at("ctx.film.weight")) film += std::abs(x);
  EXPECT_GT(film, 0.0) << "ctx.film should train away from zero";
  EXPECT_NE(before.tensors.at("ctx.goal.weight"), after.tensors.at("ctx.goal.weight"));

  TrainOptions drop = options(d, d.dir + "/drop");
  drop.steps = 1;
  drop.init_from = d.dir + "/film/" + kCheckpointFile;
  try {
    train(drop);
    FAIL() << "a goal_film checkpoint was accepted by a config without it";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("differs from --config"), std::string::npos) << e.what();
  }
}

TEST(Train, TimeLimitStopsAndSavesThenResumes) {
  const Data d = make_data("train_time");
  TrainOptions o = options(d, d.dir + "/run");
  o.time_limit_s = 1e-9;
  const TrainSummary s = train(o);
  EXPECT_FALSE(s.completed);
  EXPECT_LT(s.end_step, o.steps);
  EXPECT_TRUE(has_train_state(o.out_dir));
  o.time_limit_s = 0;
  o.resume = true;
  const TrainSummary r = train(o);
  EXPECT_EQ(r.start_step, s.end_step);
  EXPECT_TRUE(r.completed);
  // Resuming with another seed would silently change the run: refused.
  o.seed = 10;
  EXPECT_THROW(train(o), std::runtime_error);
}

#ifdef SMODP_CLI
int64_t saved_step(const std::string& dir) {
  try {
    const auto f = models::SafeTensorsFile::read(dir + "/" + kOptimizerFile);
    return std::stoll(f.metadata().at("smodp.step"));
  } catch (const std::exception&) {
    return -1;
  }
}

pid_t spawn(const std::vector<std::string>& args) {
  const pid_t pid = fork();
  if (pid == 0) {
    std::vector<char*> argv;
    for (const auto& a : args) argv.push_back(const_cast<char*>(a.c_str()));
    argv.push_back(nullptr);
    execv(argv[0], argv.data());
    _exit(127);
  }
  return pid;
}

int wait_exit(pid_t pid) {
  int status = 0;
  waitpid(pid, &status, 0);
  return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

TEST(Train, KilledRunResumesToTheSameLosses) {
  const Data d = make_data("train_kill");
  const std::string steps = "24";
  auto args = [&](const std::string& out) {
    return std::vector<std::string>{
        SMODP_CLI,     "train",   "--config",     "tiny",    "--data",    d.hdf5, "--annotations",
        d.annotations, "--steps", steps,          "--batch", "4",         "--lr", "1e-3",
        "--seed",      "3",       "--save-every", "4",       "--threads", "2",    "--out",
        out,           "-q"};
  };
  const std::string straight = d.dir + "/straight", killed = d.dir + "/killed";
  ASSERT_EQ(wait_exit(spawn(args(straight))), 0);

  const pid_t pid = spawn(args(killed));
  // Kill as soon as a mid-run checkpoint exists, so the run dies between checkpoints.
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(60);
  int64_t at = -1;
  while (std::chrono::steady_clock::now() < deadline) {
    at = saved_step(killed);
    if (at >= 4) break;
    std::this_thread::sleep_for(std::chrono::microseconds(500));
  }
  int status = 0;
  ASSERT_EQ(waitpid(pid, &status, WNOHANG), 0) << "the run finished before it could be killed";
  kill(pid, SIGKILL);
  waitpid(pid, &status, 0);
  ASSERT_TRUE(WIFSIGNALED(status));
  const int64_t left_at = saved_step(killed);
  ASSERT_GE(left_at, 4);
  ASSERT_LT(left_at, 24);

  auto resume = args(killed);
  resume.push_back("--resume");
  ASSERT_EQ(wait_exit(spawn(resume)), 0);
  const auto a = loss_rows(straight + "/losses.csv");
  const auto b = loss_rows(killed + "/losses.csv");
  ASSERT_EQ(a.size(), 25u);
  EXPECT_EQ(a, b);
  // Same weights, moments and EMA: the exported models are byte-identical.
  EXPECT_EQ(slurp(straight + "/" + kModelFile), slurp(killed + "/" + kModelFile));
  EXPECT_EQ(slurp(straight + "/" + kCheckpointFile), slurp(killed + "/" + kCheckpointFile));

#ifdef SMODP_HAVE_CONVERTER
  // The result deploys: smodp convert accepts the exported model with its tables.
  ASSERT_EQ(wait_exit(spawn({SMODP_CLI, "convert", killed + "/" + kModelFile, "--tasks",
                             killed + "/tasks.json", "--skills", killed + "/skills.json", "-o",
                             killed + "/policy.smodp"})),
            0);
  EXPECT_GT(fs::file_size(killed + "/policy.smodp"), 0u);
#endif
}
// Rows of losses.csv written so far (the header excluded): how far a run has got.
int loss_rows_written(const std::string& dir) {
  const std::string text = slurp(dir + "/losses.csv");
  int rows = 0;
  for (char c : text) rows += c == '\n';
  return rows > 0 ? rows - 1 : 0;
}

// Three kills at seeded random points: each after a random step, then a random fraction of a
// step later, so some land inside a step and some inside the writing of a checkpoint or the
// rewrite of losses.csv (--save-every 1 writes one every step). Every restart is `--resume`,
// including one after a kill before the first checkpoint. The run that finishes must have
// the uninterrupted run's losses and byte-identical checkpoint, model and tables (the optimiser
// state also records the wall time spent, so its bytes differ).
TEST(Train, KilledAtThreeSeededPointsResumesToTheSameFiles) {
  const Data d = make_data("train_kill3");
  constexpr int kSteps = 16;
  auto args = [&](const std::string& out) {
    return std::vector<std::string>{SMODP_CLI,
                                    "train",
                                    "--config",
                                    "tiny",
                                    "--data",
                                    d.hdf5,
                                    "--annotations",
                                    d.annotations,
                                    "--steps",
                                    std::to_string(kSteps),
                                    "--batch",
                                    "4",
                                    "--lr",
                                    "1e-3",
                                    "--seed",
                                    "5",
                                    "--save-every",
                                    "1",
                                    "--threads",
                                    "2",
                                    "--out",
                                    out,
                                    "-q",
                                    "--resume"};
  };
  const std::string straight = d.dir + "/straight", killed = d.dir + "/killed";
  const auto t0 = std::chrono::steady_clock::now();
  ASSERT_EQ(wait_exit(spawn(args(straight))), 0);
  const double step_s =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count() / kSteps;

  std::mt19937 rng(1217);
  std::vector<int> at(3);
  for (int& a : at) a = std::uniform_int_distribution<int>(0, kSteps - 3)(rng);
  std::sort(at.begin(), at.end());
  std::uniform_real_distribution<double> within(0.0, 1.0);
  std::string where;
  for (int a : at) {
    const pid_t pid = spawn(args(killed));
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(120);
    while (loss_rows_written(killed) < a && std::chrono::steady_clock::now() < deadline)
      std::this_thread::sleep_for(std::chrono::microseconds(200));
    std::this_thread::sleep_for(std::chrono::duration<double>(within(rng) * step_s));
    int status = 0;
    ASSERT_EQ(waitpid(pid, &status, WNOHANG), 0) << "the run finished before its kill";
    kill(pid, SIGKILL);
    waitpid(pid, &status, 0);
    ASSERT_TRUE(WIFSIGNALED(status));
    where += " " + std::to_string(loss_rows_written(killed));
  }
  std::printf("killed after step%s (losses.csv rows at each kill)\n", where.c_str());
  ASSERT_EQ(wait_exit(spawn(args(killed))), 0);
  EXPECT_EQ(loss_rows(straight + "/losses.csv"), loss_rows(killed + "/losses.csv"));
  for (const char* f : {kModelFile, kCheckpointFile, "tasks.json", "skills.json"})
    EXPECT_EQ(slurp(straight + "/" + f), slurp(killed + "/" + f)) << f;
}
// `smodp train --skip-bad-demos` on real HDF5 files: one file whose demo_0 has a NaN action
// beside a good file, and a truncated copy of the good file. Without the flag the tool stops
// at the first bad demo with its error; with it, it names each skipped file or demo and its
// reason, prints the count and trains on the rest.
TEST(Train, SkipBadDemosFlagWarnsCountsAndTrainsOnTheRest) {
  const std::string dir = test::temp_dir("train_skip_cli");
  test::FixtureOptions nan;
  nan.nan_action_step = 5;
  test::write_fixture(dir + "/good.hdf5");
  test::write_fixture(dir + "/nan.hdf5", nan);
  const std::string good = slurp(dir + "/good.hdf5");
  std::ofstream(dir + "/cut.hdf5", std::ios::binary) << good.substr(0, good.size() / 2);
  std::ofstream(dir + "/ann.json")
      << test::fixture_annotations("good").substr(0, test::fixture_annotations("good").size() - 1)
      << "," << test::fixture_annotations("nan", nan).substr(1);
  const std::string cmd = std::string(SMODP_CLI) + " train --config tiny --data " + dir +
                          " --annotations " + dir + "/ann.json --steps 2 --batch 2 -q --out " +
                          dir + "/run";
  const auto stop = testing::run_command(cmd + " 2>&1");
  EXPECT_NE(stop.status, 0);
  EXPECT_NE(stop.out.find("cut.hdf5"), std::string::npos) << stop.out;
  const auto skip = testing::run_command(cmd + " --skip-bad-demos 2>&1");
  ASSERT_EQ(skip.status, 0) << skip.out;
  EXPECT_NE(skip.out.find("train: warning: skipped " + dir + "/cut.hdf5"), std::string::npos)
      << skip.out;
  EXPECT_NE(skip.out.find("nan.hdf5:demo_0"), std::string::npos) << skip.out;
  EXPECT_NE(skip.out.find("non-finite value at step 5"), std::string::npos) << skip.out;
  EXPECT_NE(skip.out.find("train: skipped 2 bad demonstrations (--skip-bad-demos)"),
            std::string::npos)
      << skip.out;
  EXPECT_NE(skip.out.find("train: 5 demos"), std::string::npos) << skip.out;
  EXPECT_TRUE(fs::exists(dir + "/run/" + std::string(kModelFile)));
}
#endif  // SMODP_CLI

}  // namespace
}  // namespace smodp::trainer
