// `smodp demo`: its two pipelines. The default starts from the shipped `edge` model and shows
// what the SDK does with it (closed loop on `multi`, few-shot transfer to `ood` with frozen
// experts, per-expert profile); --from-scratch collects, trains and evaluates from nothing.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#if __has_include("smodp/trainer/train.h") && __has_include("smodp/converter/convert.h") && \
                                                            SMODP_HAVE_SIM
#define SMODP_HAVE_DEMO 1
#endif

namespace smodp::cli::demo {

struct ScratchOptions {
  std::string out = "out/demo";
  // tiny trains fast enough on two cores to finish in well under 30 minutes; --config edge
  // is the deployment model (give it more time with --train-minutes).
  std::string config = "tiny";
  int demos = 20;
  int heldout_demos = 2;
  int image_size = 64;
  int64_t steps = 6000;
  double train_minutes = 15.0;
  int batch = 32;
  int episodes = 5;
  // Replanning after 2 of the chunk's actions instead of the config's 8 lifts closed-loop
  // success on this simulator (docs/results.md); the converted models carry it.
  int n_exec = 2;
  std::vector<int> tasks;
  uint64_t seed = 0;
};

struct ShippedOptions {
  std::string out = "out/demo";
  std::string model;       // empty: the shipped edge_multi.smodp (found by find_shipped_model)
  int episodes = 5;        // per multi task, int8 and float32
  int transfer_demos = 5;  // per ood task
  int64_t transfer_steps = 1000;
  double transfer_minutes = 20.0;  // time limit of the transfer training (a safety net)
  int transfer_episodes = 10;      // per ood task, zero-shot and transferred
  int profile_episodes = 1;        // per multi task, under the profiler
  int batch = 32;
  uint64_t seed = 0;
  bool quick = false;  // a minute-long check that every stage connects
};

int from_scratch(const ScratchOptions& o);
int shipped(const ShippedOptions& o);

// The shipped model: targets/sim/policies/edge_multi.smodp below the working directory, or
// share/smodp/policies/ beside an installed tool. Empty if neither exists.
std::string find_shipped_model(const char* argv0);

}  // namespace smodp::cli::demo
