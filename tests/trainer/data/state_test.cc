// Checkpoint + optimiser state round trip, the crash-window repair, and the loss log.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>

#include "fixture.h"
#include "smodp/models/checkpoint.h"
#include "smodp/models/config_json.h"
#include "smodp/trainer/train_state.h"
#include "train/loss_log.h"

namespace smodp::trainer {
namespace {

namespace fs = std::filesystem;

TrainState make_state(const models::ModelConfig& cfg) {
  TrainState s;
  s.params = models::init_checkpoint(cfg, 1).tensors;
  s.ema = models::init_checkpoint(cfg, 2).tensors;
  AdamW opt(cfg, FreezeMode::kExperts, {});
  for (const auto& n : opt.trainable()) {
    s.adam_m[n] = s.params.at(n);
    s.adam_v[n].assign(s.params.at(n).size(), 0.25f);
  }
  s.step = 42;
  s.seed = 0xDEADBEEFCAFEULL;
  s.batch = 16;
  s.freeze = FreezeMode::kExperts;
  s.elapsed_s = 12.5;
  s.metadata["smodp.tasks"] = R"([{"name":"a","instruction":"b"}])";
  return s;
}

TEST(TrainState, RoundTrip) {
  const auto cfg = models::load_config("tiny");
  const std::string dir = test::temp_dir("state_rt");
  const TrainState s = make_state(cfg);
  save_train_state(dir, cfg, s, true);
  ASSERT_TRUE(has_train_state(dir));
  const TrainState r = load_train_state(dir, cfg);
  EXPECT_EQ(r.params, s.params);
  EXPECT_EQ(r.ema, s.ema);
  EXPECT_EQ(r.adam_m, s.adam_m);
  EXPECT_EQ(r.adam_v, s.adam_v);
  EXPECT_EQ(r.step, 42);
  EXPECT_EQ(r.seed, s.seed);
  EXPECT_EQ(r.batch, 16);
  EXPECT_EQ(r.freeze, FreezeMode::kExperts);
  EXPECT_DOUBLE_EQ(r.elapsed_s, 12.5);
  EXPECT_EQ(r.metadata.at("smodp.tasks"), s.metadata.at("smodp.tasks"));

  // The exported model is a plain checkpoint of the EMA weights (what smodp convert reads),
  // or of the raw weights without EMA.
  auto m = models::read_checkpoint(dir + "/" + kModelFile);
  EXPECT_EQ(m.tensors, s.ema);
  EXPECT_EQ(m.metadata.at("smodp.weights"), "ema");
  EXPECT_EQ(m.config, cfg);
  save_train_state(dir, cfg, s, false);
  EXPECT_EQ(models::read_checkpoint(dir + "/" + kModelFile).tensors, s.params);
}

TEST(TrainState, RepairsTheRenameWindowAndRejectsMismatches) {
  const auto cfg = models::load_config("tiny");
  const std::string dir = test::temp_dir("state_window");
  TrainState s = make_state(cfg);
  save_train_state(dir, cfg, s, true);
  const std::string opt = dir + "/" + kOptimizerFile;
  fs::copy_file(opt, dir + "/old_optimizer");
  s.step = 43;
  s.params.at("head.out.bias")[0] = 7.0f;
  save_train_state(dir, cfg, s, true);
  // A kill after the checkpoint's rename but before the optimiser's: new checkpoint, old
  // optimiser in place, new optimiser staged.
  fs::rename(opt, opt + ".staged");
  fs::copy_file(dir + "/old_optimizer", opt);
  const TrainState r = load_train_state(dir, cfg);
  EXPECT_EQ(r.step, 43);
  EXPECT_EQ(r.params.at("head.out.bias")[0], 7.0f);
  EXPECT_FALSE(fs::exists(opt + ".staged"));

  // Without the staged file the pair is inconsistent: a clear error, not a silent mix.
  fs::copy_file(dir + "/old_optimizer", opt, fs::copy_options::overwrite_existing);
  try {
    load_train_state(dir, cfg);
    FAIL();
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("inconsistent"), std::string::npos) << e.what();
  }
  // Another config's state is refused.
  auto other = cfg;
  other.d_model = 32;
  EXPECT_THROW(load_train_state(dir, other), std::exception);
  EXPECT_THROW(load_train_state(test::temp_dir("state_empty"), cfg), std::runtime_error);
}

TEST(LossLog, ResumeKeepsRowsUpToTheCheckpoint) {
  const std::string dir = test::temp_dir("losslog");
  const std::string path = dir + "/losses.csv";
  {
    LossLog log(path, false, 0);
    for (int k = 1; k <= 7; ++k) {
      LossRow r;
      r.step = k;
      r.terms.total = 1.0 / k;
      r.terms.diff = 0.123456789;
      r.lr = 1e-4 * k;
      r.seconds = k * 0.5;
      log.append(r);
    }
  }
  // A row cut by a kill mid-write.
  std::ofstream(path, std::ios::app) << "8,0.5,0.1";
  LossLog resumed(path, true, 5);
  ASSERT_EQ(resumed.rows().size(), 5u);
  EXPECT_EQ(resumed.rows().back().step, 5);
  EXPECT_NEAR(resumed.rows()[2].terms.total, 1.0 / 3, 1e-9);
  EXPECT_DOUBLE_EQ(resumed.rows()[0].terms.diff, 0.123456789);
  std::ifstream in(path);
  std::string header;
  std::getline(in, header);
  EXPECT_EQ(header, "step,total,diff,lb,inter,intra,lr,seconds");
  EXPECT_EQ(parse_loss_csv(std::string(std::istreambuf_iterator<char>(in), {})).size(), 5u);
}

}  // namespace
}  // namespace smodp::trainer
