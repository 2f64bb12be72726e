#include "smodp/trainer/sampler.h"

#include <algorithm>
#include <cmath>
#include <set>

#include "smodp/models/diffusion.h"
#include "smodp/models/normalize.h"

namespace smodp::trainer {
namespace {

// Distinct constants keep the permutation stream and the per-sample streams apart.
constexpr uint64_t kPermutationKey = 0x7065726D75746174ULL;
constexpr uint64_t kSampleKey = 0x73616D706C657321ULL;
constexpr uint64_t kNoiseWord = 1000;
constexpr uint64_t kProprioDropWord = 1001;

// A uniform integer in [0, n) from one 64-bit word (multiply-shift; the bias is below 2^-32
// for any n this sees).
uint64_t below(uint64_t word, uint64_t n) {
  return static_cast<uint64_t>((static_cast<unsigned __int128>(word) * n) >> 64);
}

}  // namespace

int64_t TrainingSet::total_steps() const {
  int64_t n = 0;
  for (const auto& d : demos) n += d.length;
  return n;
}

namespace {

std::vector<SkillSegment> demo_segments(const Demo& d, const AnnotationSet& annotations,
                                        double end_tolerance_s) {
  const DemoAnnotation* a = annotations.find(d.file_stem, d.instruction, d.name);
  if (!a)
    throw AnnotationError(annotations.source() + ": no annotation for " + d.where() +
                          " (looked for \"" + d.key() + "\", \"" + d.instruction + "/" + d.name +
                          "\" and \"" + d.name + "\")");
  return to_segments(*a, d.length, d.control_freq, d.where() + " (annotation \"" + d.key() + "\")",
                     end_tolerance_s);
}

}  // namespace

TrainingSet build_training_set(std::vector<Demo> demos, const AnnotationSet& annotations,
                               const EmbeddingTable& embeddings, double end_tolerance_s,
                               std::vector<std::string>* skipped) {
  if (demos.empty()) throw DataError("no demonstrations");
  TrainingSet set;
  std::set<std::string> labels, tasks;
  std::vector<Demo> kept;
  for (Demo& d : demos) {
    try {
      set.segments.push_back(demo_segments(d, annotations, end_tolerance_s));
    } catch (const AnnotationError& e) {
      if (!skipped) throw;
      skipped->push_back(e.what());
      continue;
    }
    for (const auto& s : set.segments.back()) labels.insert(s.label);
    tasks.insert(d.instruction);
    kept.push_back(std::move(d));
  }
  demos = std::move(kept);
  if (demos.empty()) throw DataError("no demonstrations left after skipping the bad ones");
  set.labels.assign(labels.begin(), labels.end());
  set.tasks.assign(tasks.begin(), tasks.end());
  for (const auto& l : set.labels) set.label_unit.push_back(unit_vector(embeddings.embed(l)));
  for (const auto& t : set.tasks) set.task_embedding.push_back(embeddings.embed(t));
  for (size_t i = 0; i < demos.size(); ++i) {
    std::vector<int> per_step(demos[i].length, -1);
    for (const auto& s : set.segments[i]) {
      const int id = static_cast<int>(
          std::lower_bound(set.labels.begin(), set.labels.end(), s.label) - set.labels.begin());
      std::fill(per_step.begin() + s.start, per_step.begin() + s.end, id);
    }
    set.step_label.push_back(std::move(per_step));
    set.demo_task.push_back(static_cast<int>(
        std::lower_bound(set.tasks.begin(), set.tasks.end(), demos[i].instruction) -
        set.tasks.begin()));
  }
  set.demos = std::move(demos);
  return set;
}

NormStats compute_stats(const TrainingSet& set, int max_frames) {
  NormStats s;
  const Demo& first = set.demos.front();
  const int p = first.proprio_dim, a = first.action_dim;
  for (const Demo& d : set.demos)
    if (d.proprio_dim != p || d.action_dim != a || d.n_views() != first.n_views() ||
        d.image_size != first.image_size)
      throw DataError(d.where() + ": its shapes differ from " + first.where() + "'s");

  // Image statistics over frames spread evenly over the concatenation of all demos.
  const int64_t frames = set.total_steps();
  const int64_t n = std::min<int64_t>(std::max(max_frames, 1), frames);
  double sum[3] = {0, 0, 0}, sq[3] = {0, 0, 0};
  int64_t count = 0;
  size_t demo = 0;
  int64_t base = 0;
  for (int64_t k = 0; k < n; ++k) {
    const int64_t g = k * frames / n;
    while (g >= base + set.demos[demo].length) base += set.demos[demo++].length;
    const Demo& d = set.demos[demo];
    const int t = static_cast<int>(g - base);
    const size_t px = static_cast<size_t>(d.image_size) * d.image_size;
    for (int v = 0; v < d.n_views(); ++v) {
      const uint8_t* im = d.image(v, t);
      for (size_t i = 0; i < px; ++i)
        for (int c = 0; c < 3; ++c) {
          const double x = im[i * 3 + c] / 255.0;
          sum[c] += x;
          sq[c] += x * x;
        }
      count += static_cast<int64_t>(px);
    }
  }
  for (int c = 0; c < 3; ++c) {
    const double m = sum[c] / count;
    const double sd = std::sqrt(std::max(sq[c] / count - m * m, 0.0));
    s.image_mean[c] = static_cast<float>(m);
    // A constant channel is centred only (division by ~0 would blow it up).
    s.image_std[c] = sd < 1e-6 ? 1.0f : static_cast<float>(sd);
  }

  std::vector<double> ps(p, 0), pq(p, 0);
  s.action_min.assign(a, INFINITY);
  s.action_max.assign(a, -INFINITY);
  for (const Demo& d : set.demos)
    for (int t = 0; t < d.length; ++t) {
      for (int j = 0; j < p; ++j) {
        const double x = d.proprio[static_cast<size_t>(t) * p + j];
        ps[j] += x;
        pq[j] += x * x;
      }
      for (int j = 0; j < a; ++j) {
        const float x = d.actions[static_cast<size_t>(t) * a + j];
        s.action_min[j] = std::min(s.action_min[j], x);
        s.action_max[j] = std::max(s.action_max[j], x);
      }
    }
  for (int j = 0; j < p; ++j) {
    const double m = ps[j] / frames;
    s.proprio_mean.push_back(static_cast<float>(m));
    const double sd = std::sqrt(std::max(pq[j] / frames - m * m, 0.0));
    s.proprio_std.push_back(std::max(static_cast<float>(sd), models::kProprioStdFloor));
  }
  return s;
}

void write_stats(const NormStats& s, TensorMap* params) {
  auto put = [&](const char* name, const float* v, size_t n) {
    auto it = params->find(name);
    if (it == params->end() || it->second.size() != n)
      throw std::invalid_argument(std::string("write_stats: tensor ") + name +
                                  " missing or of another size than the data's");
    std::copy_n(v, n, it->second.begin());
  };
  put("norm.image_mean", s.image_mean, 3);
  put("norm.image_std", s.image_std, 3);
  put("norm.proprio_mean", s.proprio_mean.data(), s.proprio_mean.size());
  put("norm.proprio_std", s.proprio_std.data(), s.proprio_std.size());
  put("norm.action_min", s.action_min.data(), s.action_min.size());
  put("norm.action_max", s.action_max.data(), s.action_max.size());
}

NormStats read_stats(const TensorMap& params) {
  NormStats s;
  const auto& im = params.at("norm.image_mean");
  const auto& is = params.at("norm.image_std");
  std::copy_n(im.begin(), 3, s.image_mean);
  std::copy_n(is.begin(), 3, s.image_std);
  s.proprio_mean = params.at("norm.proprio_mean");
  s.proprio_std = params.at("norm.proprio_std");
  s.action_min = params.at("norm.action_min");
  s.action_max = params.at("norm.action_max");
  return s;
}

void fill_images(const Demo& d, int t, int n_frames, const int* off_x, const int* off_y,
                 float* out) {
  const int S = d.image_size;
  for (int v = 0; v < d.n_views(); ++v)
    for (int f = 0; f < n_frames; ++f) {
      // History frames before the demo's start repeat its first frame.
      const int src_t = std::max(0, t - (n_frames - 1 - f));
      const uint8_t* src = d.image(v, src_t);
      float* dst = out + static_cast<size_t>(v * n_frames + f) * S * S * 3;
      for (int y = 0; y < S; ++y) {
        const int sy = std::clamp(y + off_y[v] - kShiftPad, 0, S - 1);
        for (int x = 0; x < S; ++x) {
          const int sx = std::clamp(x + off_x[v] - kShiftPad, 0, S - 1);
          const uint8_t* p = src + (static_cast<size_t>(sy) * S + sx) * 3;
          float* q = dst + (static_cast<size_t>(y) * S + x) * 3;
          q[0] = p[0];
          q[1] = p[1];
          q[2] = p[2];
        }
      }
    }
}

Sampler::Sampler(const TrainingSet& set, const models::ModelConfig& cfg, const NormStats& stats,
                 uint64_t seed, const SamplerOptions& options)
    : set_(set),
      cfg_(cfg),
      stats_(stats),
      seed_(seed),
      augment_(options.augment),
      proprio_dropout_(options.proprio_dropout) {
  const double cap = options.x0_weight_cap;
  if (!(proprio_dropout_ >= 0 && proprio_dropout_ <= 1))
    throw DataError("proprio dropout must be in [0, 1], got " + std::to_string(proprio_dropout_));
  if (!(cap >= 1 && std::isfinite(cap)))
    throw DataError("the x0 weight cap must be a finite number >= 1, got " + std::to_string(cap));
  if (cap > 1) {
    std::vector<double> ab(cfg.train_steps);
    models::alphas_cumprod(cfg, ab.data());
    for (double a : ab)
      step_weight_.push_back(static_cast<float>(std::clamp((1 - a) / a, 1.0, cap)));
  }
  const int repeat = options.first_skill_repeat;
  if (repeat < 1)
    throw DataError("the first skill segment's repeat must be >= 1, got " + std::to_string(repeat));
  for (int d = 0; d < static_cast<int>(set.demos.size()); ++d) {
    for (int t = 0; t < set.demos[d].length; ++t) items_.emplace_back(d, t);
    const std::vector<int>& label = set.step_label[d];
    for (int k = 1; k < repeat; ++k)
      for (int t = 0; t < set.demos[d].length && label[t] == label[0]; ++t)
        items_.emplace_back(d, t);
  }
  if (items_.empty()) throw DataError("no samples");
}

const std::vector<uint32_t>& Sampler::permutation(int64_t epoch) {
  if (epoch != perm_epoch_) {
    const uint64_t key = models::noise_word(seed_ ^ kPermutationKey, static_cast<uint64_t>(epoch));
    perm_.resize(items_.size());
    for (size_t i = 0; i < perm_.size(); ++i) perm_[i] = static_cast<uint32_t>(i);
    for (size_t i = perm_.size() - 1; i > 0; --i)
      std::swap(perm_[i], perm_[below(models::noise_word(key, i), i + 1)]);
    perm_epoch_ = epoch;
  }
  return perm_;
}

std::pair<int, int> Sampler::item(int64_t position) {
  const int64_t n = static_cast<int64_t>(items_.size());
  return items_[permutation(position / n)[position % n]];
}

void Sampler::sample(int64_t step, int batch_size, Batch* out) {
  const int V = cfg_.n_views, NF = cfg_.n_frames, S = cfg_.image_size;
  const int P = cfg_.proprio_dim, U = cfg_.text_dim, H = cfg_.horizon, A = cfg_.action_dim;
  const size_t img = static_cast<size_t>(V) * NF * S * S * 3;
  out->size = batch_size;
  out->images.resize(img * batch_size);
  out->proprio.resize(static_cast<size_t>(P) * batch_size);
  out->goal.resize(static_cast<size_t>(U) * batch_size);
  out->x0.resize(static_cast<size_t>(H) * A * batch_size);
  out->eps.resize(static_cast<size_t>(H) * A * batch_size);
  out->t.resize(batch_size);
  out->skill.resize(static_cast<size_t>(U) * batch_size);
  out->weight.resize(step_weight_.empty() ? 0 : batch_size);
  const uint64_t step_key = models::noise_word(seed_ ^ kSampleKey, static_cast<uint64_t>(step));
  std::vector<int> ox(V, kShiftPad), oy(V, kShiftPad);
  for (int b = 0; b < batch_size; ++b) {
    const auto [di, t] = item(step * batch_size + b);
    const Demo& d = set_.demos[di];
    const uint64_t key = models::noise_word(step_key, static_cast<uint64_t>(b));
    out->t[b] = static_cast<int>(below(models::noise_word(key, 0), cfg_.train_steps));
    if (!step_weight_.empty()) out->weight[b] = step_weight_[out->t[b]];
    // One shift per camera, shared by its history frames so the frames stay registered.
    for (int v = 0; v < V && augment_; ++v) {
      ox[v] = static_cast<int>(below(models::noise_word(key, 1 + 2 * v), 2 * kShiftPad + 1));
      oy[v] = static_cast<int>(below(models::noise_word(key, 2 + 2 * v), 2 * kShiftPad + 1));
    }
    fill_images(d, t, NF, ox.data(), oy.data(), out->images.data() + img * b);
    const float* proprio = d.proprio.data() + static_cast<size_t>(t) * P;
    // Compared as a 53-bit fraction so that 0 drops none and 1 drops all.
    const double u = static_cast<double>(models::noise_word(key, kProprioDropWord) >> 11) * 0x1p-53;
    if (u < proprio_dropout_) proprio = stats_.proprio_mean.data();
    std::copy_n(proprio, P, out->proprio.data() + P * b);
    const auto& goal = set_.task_embedding[set_.demo_task[di]];
    std::copy(goal.begin(), goal.end(), out->goal.begin() + static_cast<size_t>(U) * b);
    const auto& skill = set_.label_unit[set_.step_label[di][t]];
    std::copy(skill.begin(), skill.end(), out->skill.begin() + static_cast<size_t>(U) * b);
    float* x0 = out->x0.data() + static_cast<size_t>(H) * A * b;
    for (int i = 0; i < H; ++i) {
      // Past the demo's end the last action repeats (the robot holds its final command).
      const int src = std::min(t + i, d.length - 1);
      for (int j = 0; j < A; ++j)
        x0[i * A + j] = models::normalize_action(d.actions[static_cast<size_t>(src) * A + j],
                                                 stats_.action_min[j], stats_.action_max[j]);
    }
    models::initial_noise(models::noise_word(key, kNoiseWord),
                          out->eps.data() + static_cast<size_t>(H) * A * b, H * A);
  }
}

}  // namespace smodp::trainer
