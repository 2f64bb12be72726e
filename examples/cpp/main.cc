// Loads a .smodp policy with PolicyRunner into an arena the caller owns, samples one action
// chunk from a synthetic observation (mid-grey frames, zero joint state) and prints it.
// Usage: smodp_example_cpp model.smodp [task]
#include <cstdio>
#include <cstdlib>
#include <memory>
#include <vector>

#include "smodp/runtime/model_file.h"
#include "smodp/runtime/policy.h"
#include "smodp/sdk/policy_runner.h"

int main(int argc, char** argv) {
  using namespace smodp;
  if (argc < 2) {
    std::fprintf(stderr, "usage: %s model.smodp [task]\n", argv[0]);
    return 2;
  }
  // Size the arena from the file first, as a robot that allocates once at start-up would.
  runtime::MappedFile file;
  uint64_t arena_bytes = 0;
  runtime::Status s = runtime::MappedFile::open(argv[1], &file);
  if (s.ok()) s = runtime::peek_arena_bytes(file.data(), file.size(), &arena_bytes);
  if (!s.ok()) {
    std::fprintf(stderr, "%s: %s\n", runtime::to_string(s.code), s.message);
    return 1;
  }
  const size_t rounded = (arena_bytes + runtime::kArenaAlignment - 1) / runtime::kArenaAlignment *
                         runtime::kArenaAlignment;
  void* arena = std::aligned_alloc(runtime::kArenaAlignment, rounded);

  sdk::RunnerOptions options;
  options.arena = arena;
  options.arena_bytes = rounded;
  std::unique_ptr<sdk::PolicyRunner> runner;
  s = sdk::PolicyRunner::load(argv[1], options, &runner);
  if (!s.ok()) {
    std::fprintf(stderr, "%s\n", s.message);
    std::free(arena);
    return 1;
  }
  const models::ModelConfig& c = runner->config();
  const size_t frame = static_cast<size_t>(c.image_size) * c.image_size * 3;
  std::vector<uint8_t> pixels(frame * c.n_views * c.n_frames, 128);
  std::vector<const uint8_t*> images;
  for (int i = 0; i < c.n_views * c.n_frames; ++i) images.push_back(pixels.data() + i * frame);
  std::vector<float> proprio(c.proprio_dim, 0.0f), zero_goal(c.text_dim, 0.0f);

  runtime::Observation obs;
  obs.images = images.data();
  obs.image_count = static_cast<int>(images.size());
  obs.image_width = obs.image_height = c.image_size;
  obs.proprio = proprio.data();
  obs.proprio_dim = c.proprio_dim;
  runtime::Goal goal = runtime::Goal::raw(zero_goal.data(), c.text_dim);
  if (argc > 2) {
    const int task = runner->find_task(argv[2]);
    if (task < 0) {
      std::fprintf(stderr, "the model has no task '%s'\n", argv[2]);
      std::free(arena);
      return 1;
    }
    goal = runtime::Goal::task(task);
  }
  runtime::ActResult r;
  s = runner->act(obs, goal, 1, &r);
  if (s.ok()) {
    std::printf("%s: %d x %d actions, arena %zu bytes (caller's), skill '%s'\n", c.name, r.horizon,
                r.action_dim, runner->arena_bytes(), r.skill_label ? r.skill_label : "");
    for (int t = 0; t < r.horizon; ++t) {
      for (int j = 0; j < r.action_dim; ++j)
        std::printf("%s%9.5f", j ? " " : "", r.actions[t * r.action_dim + j]);
      std::printf("\n");
    }
  } else {
    std::fprintf(stderr, "act: %s: %s\n", runtime::to_string(s.code), s.message);
  }
  runner.reset();  // the policy goes before the arena it lives in
  std::free(arena);
  return s.ok() ? 0 : 1;
}
