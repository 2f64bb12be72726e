// The profiled run: mapping, arena patterns, the profiler's memory and the chunk records.

#include <algorithm>
#include <cstdlib>
#include <cstring>
#include <stdexcept>

#include "profile.h"
#include "smodp/models/diffusion.h"

namespace smodp::profile {
namespace {

void fail(const std::string& what, const runtime::Status& s) {
  throw std::runtime_error(what + ": " + runtime::to_string(s.code) + ": " + s.message);
}

}  // namespace

Session::Session(const SessionOptions& o) : opts_(o) {
  runtime::Status s = runtime::ModelFile::open(o.model.c_str(), &model_);
  if (!s.ok()) throw std::runtime_error(s.message);
  const auto& c = view_.config();
  const size_t arena = (view_.arena_bytes() + 63) / 64 * 64;
  arena_ = static_cast<uint8_t*>(std::aligned_alloc(runtime::kArenaAlignment, arena));
  if (!arena_) throw std::runtime_error("cannot allocate the arena");
  const size_t pb = runtime::Profiler::required_bytes(c, std::max(1, o.max_chunks));
  prof_mem_.resize(pb / 8 + 1);
  s = prof_.init(c, std::max(1, o.max_chunks), prof_mem_.data(), prof_mem_.size() * 8);
  if (!s.ok()) fail("profiler", s);
  runtime::PolicyOptions po;
  if (!runtime::parse_kernel_path(o.kernel.c_str(), &po.kernel))
    throw std::runtime_error("unknown kernel path '" + o.kernel + "'");
  po.dense_experts = o.dense_experts;
  po.threads = o.threads;
  po.profiler = &prof_;
  // The pattern goes under everything, before create: what create writes (the weight table,
  // the schedule, precomputed embeddings) counts as touched like what act() writes.
  fill_pattern(0xA5);
  s = runtime::Policy::create(view_, arena_, view_.arena_bytes(), po, &policy_);
  if (!s.ok()) fail(o.model, s);
}

Session::~Session() {
  std::free(arena_);
}

int Session::find_task(const std::string& name) const {
  return view_.find_task(name.c_str());
}

void Session::fill_pattern(uint8_t pattern) {
  std::memset(arena_, pattern, view_.arena_bytes());
}

std::vector<int64_t> Session::scan(uint8_t pattern) const {
  const auto& plan = view_.plan();
  std::vector<int64_t> hw(plan.count, -1);
  for (int i = 0; i < plan.count; ++i) {
    const auto& b = plan.buffers[i];
    for (int64_t k = static_cast<int64_t>(b.size) - 1; k >= 0; --k)
      if (arena_[b.offset + k] != pattern) {
        hw[i] = k;
        break;
      }
  }
  return hw;
}

const runtime::ActResult& Session::act(const runtime::Observation& obs, const runtime::Goal& goal,
                                       uint64_t seed, const std::string& source, int time_step,
                                       const std::string& annotated) {
  if (!have_first_) {
    const size_t px = static_cast<size_t>(obs.image_width) * obs.image_height * 3;
    for (int i = 0; i < obs.image_count; ++i)
      first_images_.emplace_back(obs.images[i], obs.images[i] + px);
    first_proprio_.assign(obs.proprio, obs.proprio + obs.proprio_dim);
    first_task_ = goal.embedding ? -1 : goal.task_index;
    if (goal.embedding) first_goal_.assign(goal.embedding, goal.embedding + goal.embedding_dim);
    first_seed_ = seed;
    have_first_ = true;
  }
  const runtime::Status s = policy_.act(obs, goal, seed, &last_);
  if (!s.ok()) fail("policy", s);
  ChunkRecord r;
  r.source = source;
  r.time_step = time_step;
  r.annotated = annotated;
  r.predicted = last_.skill_index;
  if (last_.experts) r.experts.assign(last_.experts, last_.experts + last_.n_layers * last_.top_k);
  records_.push_back(std::move(r));
  return last_;
}

void Session::act_random(int i) {
  const auto& c = config();
  const size_t px = static_cast<size_t>(c.image_size) * c.image_size * 3;
  std::vector<std::vector<uint8_t>> images(c.n_views * c.n_frames, std::vector<uint8_t>(px));
  std::vector<const uint8_t*> ptrs;
  for (size_t v = 0; v < images.size(); ++v) {
    for (size_t k = 0; k < px; ++k)
      images[v][k] = static_cast<uint8_t>(models::noise_word(0x5eed + i, v * px + k) >> 56);
    ptrs.push_back(images[v].data());
  }
  std::vector<float> proprio(c.proprio_dim), goal(c.text_dim);
  for (int k = 0; k < c.proprio_dim; ++k)
    proprio[k] = static_cast<float>(
        static_cast<double>(models::noise_word(0xf00d + i, k) >> 11) * 0x1p-53 * 2 - 1);
  for (int k = 0; k < c.text_dim; ++k) goal[k] = (k % 7) * 0.05f - 0.15f;
  runtime::Observation obs;
  obs.images = ptrs.data();
  obs.image_count = static_cast<int>(ptrs.size());
  obs.image_width = obs.image_height = c.image_size;
  obs.proprio = proprio.data();
  obs.proprio_dim = c.proprio_dim;
  const int tasks = view_.task_count();
  const runtime::Goal g =
      tasks > 0 ? runtime::Goal::task(i % tasks) : runtime::Goal::raw(goal.data(), c.text_dim);
  act(obs, g, static_cast<uint64_t>(i), "random", i, "");
}

std::vector<int64_t> Session::arena_high_water() {
  std::vector<int64_t> hw = scan(0xA5);
  if (!have_first_) return hw;
  // Replay the first chunk over the second pattern with a policy of its own (no profiler, so
  // the profile's totals stay those of the run); its create rewrites what the run's policy
  // needs, with the same values.
  fill_pattern(0x5A);
  runtime::PolicyOptions po;
  runtime::parse_kernel_path(opts_.kernel.c_str(), &po.kernel);
  po.dense_experts = opts_.dense_experts;
  po.threads = opts_.threads;
  runtime::Policy replay;
  runtime::Status s = runtime::Policy::create(view_, arena_, view_.arena_bytes(), po, &replay);
  if (!s.ok()) fail("replay", s);
  std::vector<const uint8_t*> ptrs;
  for (const auto& im : first_images_) ptrs.push_back(im.data());
  runtime::Observation obs;
  obs.images = ptrs.data();
  obs.image_count = static_cast<int>(ptrs.size());
  obs.image_width = obs.image_height = config().image_size;
  obs.proprio = first_proprio_.data();
  obs.proprio_dim = static_cast<int>(first_proprio_.size());
  const runtime::Goal g =
      first_task_ >= 0
          ? runtime::Goal::task(first_task_)
          : runtime::Goal::raw(first_goal_.data(), static_cast<int>(first_goal_.size()));
  runtime::ActResult r;
  s = replay.act(obs, g, first_seed_, &r);
  if (!s.ok()) fail("replay", s);
  const std::vector<int64_t> hw2 = scan(0x5A);
  for (size_t i = 0; i < hw.size(); ++i) hw[i] = std::max(hw[i], hw2[i]);
  return hw;
}

}  // namespace smodp::profile
