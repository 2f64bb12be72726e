// Normalisation statistics and the seeded minibatch sampler.
#include "smodp/trainer/sampler.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <map>
#include <set>
#include <vector>

#include "fixture.h"
#include "smodp/models/checkpoint.h"
#include "smodp/models/config_json.h"
#include "smodp/models/diffusion.h"
#include "smodp/models/normalize.h"

namespace smodp::trainer {
namespace {

SamplerOptions no_augment() {
  SamplerOptions o;
  o.augment = false;
  return o;
}

SamplerOptions with_dropout(double p) {
  SamplerOptions o;
  o.proprio_dropout = p;
  return o;
}

SamplerOptions with_cap(double c) {
  SamplerOptions o;
  o.x0_weight_cap = c;
  return o;
}

SamplerOptions with_repeat(int k) {
  SamplerOptions o;
  o.first_skill_repeat = k;
  return o;
}

struct Fixture {
  models::ModelConfig cfg;
  TrainingSet set;
  NormStats stats;
};

Fixture make(const std::string& name, int n_frames = 1, int demos = 3) {
  Fixture f;
  f.cfg = models::load_config("tiny");
  f.cfg.n_frames = n_frames;
  const std::string dir = test::temp_dir(name);
  test::FixtureOptions o;
  o.demos = demos;
  test::write_fixture(dir + "/task.hdf5", o);
  auto demos_read = read_demo_file(dir + "/task.hdf5", DataOptions{}, &f.cfg);
  f.set = build_training_set(std::move(demos_read),
                             AnnotationSet::parse(test::fixture_annotations("task", o), "a"),
                             EmbeddingTable(f.cfg.text_dim));
  f.stats = compute_stats(f.set);
  return f;
}

TEST(Stats, MatchTheData) {
  const Fixture f = make("stats");
  // Actions: fixture_action(d, t, j) = 0.01 t (j+1) - 0.1 d (+0.5 for j = 6), d in 0..2.
  for (int j = 0; j < 7; ++j) {
    const float off = j == 6 ? 0.5f : 0.0f;
    EXPECT_NEAR(f.stats.action_min[j], -0.2f + off, 1e-6);
    EXPECT_NEAR(f.stats.action_max[j], 0.19f * (j + 1) + off, 1e-6);
  }
  // Joint j: 0.1 j + 0.02 t + d -> mean 0.1 j + 0.19 + 1, var = var(0.02 t) + var(d).
  const double var_t = 0.0004 * (400 - 1) / 12.0, var_d = 2.0 / 3.0;
  for (int j = 0; j < 7; ++j) {
    EXPECT_NEAR(f.stats.proprio_mean[j], 0.1 * j + 0.19 + 1, 1e-5);
    EXPECT_NEAR(f.stats.proprio_std[j], std::sqrt(var_t + var_d), 1e-5);
  }
  EXPECT_NEAR(f.stats.proprio_mean[7], 0.04, 1e-6);
  // Constant in the data: stored as the floor, so a run-time deviation is not blown up.
  EXPECT_EQ(f.stats.proprio_std[7], models::kProprioStdFloor);
  // Image statistics over every frame (60 <= 256): the pixel pattern's mean and std.
  double sum[3] = {0, 0, 0}, sq[3] = {0, 0, 0};
  for (int d = 0; d < 3; ++d)
    for (int v = 0; v < 2; ++v)
      for (int t = 0; t < 20; ++t)
        for (int y = 0; y < 64; ++y)
          for (int x = 0; x < 64; ++x)
            for (int c = 0; c < 3; ++c) {
              const double p = test::fixture_pixel(d, v, t, y, x, c) / 255.0;
              sum[c] += p;
              sq[c] += p * p;
            }
  const double n = 3.0 * 2 * 20 * 64 * 64;
  for (int c = 0; c < 3; ++c) {
    EXPECT_NEAR(f.stats.image_mean[c], sum[c] / n, 1e-5);
    EXPECT_NEAR(f.stats.image_std[c], std::sqrt(sq[c] / n - (sum[c] / n) * (sum[c] / n)), 1e-5);
  }
  // Written into (and read back from) the norm.* tensors of a checkpoint.
  auto params = models::init_checkpoint(f.cfg, 1).tensors;
  write_stats(f.stats, &params);
  EXPECT_EQ(params.at("norm.action_max"), f.stats.action_max);
  const NormStats back = read_stats(params);
  EXPECT_EQ(back.proprio_std, f.stats.proprio_std);
  EXPECT_EQ(back.image_mean[2], f.stats.image_mean[2]);
}

TEST(Sampler, ChunkRepeatsTheLastActionPastTheEnd) {
  Fixture f = make("chunk_end");
  Sampler s(f.set, f.cfg, f.stats, 7, no_augment());
  const int H = f.cfg.horizon, A = f.cfg.action_dim;
  Batch b;
  bool saw_end = false;
  // Over an epoch every (demo, t) is drawn; check each chunk against the demo.
  const int per_epoch = 60, B = 4;
  for (int step = 0; step < per_epoch / B; ++step) {
    s.sample(step, B, &b);
    for (int i = 0; i < B; ++i) {
      const auto [d, t] = s.item(static_cast<int64_t>(step) * B + i);
      const Demo& demo = f.set.demos[d];
      for (int h = 0; h < H; ++h) {
        const int src = std::min(t + h, demo.length - 1);
        saw_end = saw_end || t + h >= demo.length;
        for (int j = 0; j < A; ++j)
          ASSERT_FLOAT_EQ(b.x0[(i * H + h) * A + j],
                          models::normalize_action(test::fixture_action(demo.index, src, j),
                                                   f.stats.action_min[j], f.stats.action_max[j]));
      }
      for (int j = 0; j < 9; ++j) ASSERT_EQ(b.proprio[i * 9 + j], demo.proprio[t * 9 + j]);
      // Skill: the unit embedding of the label at the chunk's first step (split at step 10).
      const int label = t < 10 ? 0 : 1;
      for (int u = 0; u < f.cfg.text_dim; ++u)
        ASSERT_EQ(b.skill[i * f.cfg.text_dim + u], f.set.label_unit[label][u]);
      ASSERT_EQ(b.goal[i * f.cfg.text_dim], f.set.task_embedding[0][0]);
      ASSERT_GE(b.t[i], 0);
      ASSERT_LT(b.t[i], f.cfg.train_steps);
    }
  }
  EXPECT_TRUE(saw_end);
  // Normalised actions lie in [-1, 1].
  for (float x : b.x0) {
    EXPECT_GE(x, -1.0f - 1e-6f);
    EXPECT_LE(x, 1.0f + 1e-6f);
  }
}

TEST(Sampler, EpochVisitsEveryStepOnce) {
  Fixture f = make("epoch");
  Sampler s(f.set, f.cfg, f.stats, 3);
  for (int epoch = 0; epoch < 2; ++epoch) {
    std::set<std::pair<int, int>> seen;
    for (int p = 0; p < 60; ++p) seen.insert(s.item(epoch * 60 + p));
    EXPECT_EQ(seen.size(), 60u);
  }
  // Different epochs are shuffled differently.
  bool differs = false;
  for (int p = 0; p < 60; ++p) differs = differs || s.item(p) != s.item(60 + p);
  EXPECT_TRUE(differs);
}

TEST(Sampler, DeterministicForASeedAndIndependentOfHistory) {
  Fixture f = make("determinism");
  Sampler a(f.set, f.cfg, f.stats, 11), b(f.set, f.cfg, f.stats, 11), c(f.set, f.cfg, f.stats, 12);
  Batch x, y, z, w;
  a.sample(5, 4, &x);
  // b reaches step 5 after other steps (as a resumed run would not): same batch.
  b.sample(0, 4, &w);
  b.sample(17, 4, &w);
  b.sample(5, 4, &y);
  c.sample(5, 4, &z);
  EXPECT_EQ(x.images, y.images);
  EXPECT_EQ(x.x0, y.x0);
  EXPECT_EQ(x.eps, y.eps);
  EXPECT_EQ(x.t, y.t);
  EXPECT_NE(x.eps, z.eps);
  EXPECT_NE(x.images, z.images);
  // eps is standard normal: over a few batches, mean ~0 and variance ~1.
  double s1 = 0, s2 = 0;
  int n = 0;
  for (int step = 0; step < 25; ++step) {
    a.sample(step, 8, &x);
    for (float e : x.eps) s1 += e, s2 += e * e, ++n;
  }
  EXPECT_NEAR(s1 / n, 0.0, 0.05);
  EXPECT_NEAR(s2 / n, 1.0, 0.08);
}

// Proprio dropout: a dropped sample carries the statistics' mean (0 once normalised), the
// others the demo's own proprio; the share dropped follows the option, the choice is seeded,
// and the rest of the batch is the batch without dropout.
TEST(Sampler, ProprioDropoutReplacesTheShareAskedByTheMean) {
  Fixture f = make("proprio_dropout");
  const int P = f.cfg.proprio_dim, B = 8, steps = 50;
  Sampler none(f.set, f.cfg, f.stats, 5, with_dropout(0.0)),
      half(f.set, f.cfg, f.stats, 5, with_dropout(0.5)),
      again(f.set, f.cfg, f.stats, 5, with_dropout(0.5)),
      all(f.set, f.cfg, f.stats, 5, with_dropout(1.0));
  const std::vector<float> mean(f.stats.proprio_mean.begin(), f.stats.proprio_mean.end());
  int dropped = 0;
  for (int step = 0; step < steps; ++step) {
    Batch a, b, c, d;
    none.sample(step, B, &a);
    half.sample(step, B, &b);
    again.sample(step, B, &c);
    all.sample(step, B, &d);
    EXPECT_EQ(b.proprio, c.proprio);
    EXPECT_EQ(a.images, b.images);
    EXPECT_EQ(a.x0, b.x0);
    EXPECT_EQ(a.eps, b.eps);
    for (int i = 0; i < B; ++i) {
      const auto row = [&](const Batch& x) {
        return std::vector<float>(x.proprio.begin() + P * i, x.proprio.begin() + P * (i + 1));
      };
      const auto [di, t] = none.item(static_cast<int64_t>(step) * B + i);
      const std::vector<float> own(f.set.demos[di].proprio.begin() + P * t,
                                   f.set.demos[di].proprio.begin() + P * (t + 1));
      EXPECT_EQ(row(a), own);
      EXPECT_EQ(row(d), mean);
      EXPECT_TRUE(row(b) == own || row(b) == mean);
      dropped += row(b) == mean && own != mean;
    }
  }
  // 400 draws at p = 0.5: 200 +- 10 (one sigma); +-50 is five sigma.
  EXPECT_NEAR(dropped, steps * B / 2, 50);
  EXPECT_THROW(Sampler(f.set, f.cfg, f.stats, 5, with_dropout(1.5)), DataError);
  EXPECT_THROW(Sampler(f.set, f.cfg, f.stats, 5, with_dropout(-0.1)), DataError);
}

// The x0 weight: each sample weighs clamp((1 - abar_t) / abar_t, 1, cap) for its own step t;
// cap 1 leaves the weights empty (the plain loss) and changes nothing else in the batch.
TEST(Sampler, X0WeightFollowsTheNoiseLevelUpToTheCap) {
  Fixture f = make("x0_weight");
  Sampler plain(f.set, f.cfg, f.stats, 3), weighted(f.set, f.cfg, f.stats, 3, with_cap(10.0));
  std::vector<double> ab(f.cfg.train_steps);
  models::alphas_cumprod(f.cfg, ab.data());
  bool low = false, mid = false, capped = false;
  for (int step = 0; step < 40; ++step) {
    Batch a, b;
    plain.sample(step, 8, &a);
    weighted.sample(step, 8, &b);
    EXPECT_TRUE(a.weight.empty());
    ASSERT_EQ(b.weight.size(), 8u);
    EXPECT_EQ(a.t, b.t);
    EXPECT_EQ(a.x0, b.x0);
    EXPECT_EQ(a.eps, b.eps);
    for (int i = 0; i < 8; ++i) {
      const double r = (1 - ab[b.t[i]]) / ab[b.t[i]];
      EXPECT_FLOAT_EQ(b.weight[i], static_cast<float>(std::clamp(r, 1.0, 10.0)));
      low |= r < 1;
      mid |= r > 1 && r < 10;
      capped |= r > 10;
    }
  }
  EXPECT_TRUE(low && mid && capped);  // the draws cover all three parts of the clamp
  EXPECT_THROW(Sampler(f.set, f.cfg, f.stats, 3, with_cap(0.5)), DataError);
  EXPECT_THROW(Sampler(f.set, f.cfg, f.stats, 3, with_cap(INFINITY)), DataError);
}

// First-segment repeat: an epoch holds every step once plus each demo's first skill segment
// K - 1 more times, so those steps are drawn K times as often; K = 1 is the plain epoch and
// K < 1 is refused.
TEST(Sampler, FirstSkillRepeatDrawsTheOpeningSegmentKTimesPerEpoch) {
  Fixture f = make("first_skill_repeat");
  int steps = 0, first = 0;
  for (size_t d = 0; d < f.set.demos.size(); ++d) {
    steps += f.set.demos[d].length;
    const auto& label = f.set.step_label[d];
    for (int t = 0; t < f.set.demos[d].length && label[t] == label[0]; ++t) ++first;
  }
  ASSERT_GT(first, 0);
  ASSERT_LT(first, steps);  // the fixture's demos have more than one segment
  const int K = 3, epoch = steps + (K - 1) * first;
  Sampler plain(f.set, f.cfg, f.stats, 2), repeated(f.set, f.cfg, f.stats, 2, with_repeat(K));
  std::map<std::pair<int, int>, int> count;
  for (int p = 0; p < epoch; ++p) ++count[repeated.item(p)];
  for (size_t d = 0; d < f.set.demos.size(); ++d) {
    const auto& label = f.set.step_label[d];
    bool opening = true;
    for (int t = 0; t < f.set.demos[d].length; ++t) {
      opening = opening && label[t] == label[0];
      EXPECT_EQ((count[{static_cast<int>(d), t}]), opening ? K : 1) << d << " " << t;
    }
  }
  std::set<std::pair<int, int>> once;
  for (int p = 0; p < steps; ++p) once.insert(plain.item(p));
  EXPECT_EQ(static_cast<int>(once.size()), steps);
  EXPECT_THROW(Sampler(f.set, f.cfg, f.stats, 2, with_repeat(0)), DataError);
}

TEST(Sampler, RandomShiftPadsByReplicationAndCropsBack) {
  Fixture f = make("shift", 1, 1);
  const Demo& d = f.set.demos[0];
  std::vector<float> img(2 * 64 * 64 * 3);
  const int ox[2] = {0, 8}, oy[2] = {8, 4};  // view 0: 4 px right/up, view 1: left only
  fill_images(d, 6, 1, ox, oy, img.data());
  for (int v = 0; v < 2; ++v)
    for (int y = 0; y < 64; ++y)
      for (int x = 0; x < 64; ++x) {
        const int sy = std::clamp(y + oy[v] - kShiftPad, 0, 63);
        const int sx = std::clamp(x + ox[v] - kShiftPad, 0, 63);
        for (int c = 0; c < 3; ++c)
          ASSERT_EQ(img[((v * 64 + y) * 64 + x) * 3 + c], test::fixture_pixel(0, v, 6, sy, sx, c));
      }
  // Augmentation moves the picture by at most kShiftPad pixels: with it on, some sample differs
  // from the unshifted frame, and off it equals the frame exactly.
  Sampler on(f.set, f.cfg, f.stats, 5, SamplerOptions{}),
      off(f.set, f.cfg, f.stats, 5, no_augment());
  Batch a, b;
  on.sample(0, 8, &a);
  off.sample(0, 8, &b);
  EXPECT_NE(a.images, b.images);
  const auto [di, t] = off.item(0);
  EXPECT_EQ(b.images[0], test::fixture_pixel(0, 0, t, 0, 0, 0));
}

TEST(Sampler, HistoryRepeatsTheFirstFrame) {
  Fixture f = make("history", 3, 1);
  const Demo& d = f.set.demos[0];
  const int S = 64, NF = 3;
  std::vector<float> img(2 * NF * S * S * 3);
  const int none[2] = {kShiftPad, kShiftPad};
  fill_images(d, 1, NF, none, none, img.data());
  // Frames (oldest first) of t = 1 with 3 frames: 0 (repeated), 0, 1; index view * NF + frame.
  const int expect_t[NF] = {0, 0, 1};
  for (int v = 0; v < 2; ++v)
    for (int fr = 0; fr < NF; ++fr)
      for (int px : {0, 100, 4095})
        EXPECT_EQ(img[((v * NF + fr) * S * S + px) * 3 + 1],
                  test::fixture_pixel(0, v, expect_t[fr], px / S, px % S, 1));
}

}  // namespace
}  // namespace smodp::trainer
