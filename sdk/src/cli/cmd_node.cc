// `smodp node`: the policy node on a DDS domain, until SIGINT or SIGTERM. The sim-over-DDS
// commands (`smodp sim serve`, `smodp eval --via-dds`) live here too: they are the robot side
// of the same interface.
#include <signal.h>

#include <CLI/CLI.hpp>
#include <cstdio>
#include <ctime>
#include <fstream>

#if SMODP_HAVE_DDS
#include "smodp/dds/node.h"
#endif
#if SMODP_HAVE_DDS && SMODP_HAVE_SIM
#include "smodp/sim/dds_robot.h"
#endif

namespace smodp::cli {

#if SMODP_HAVE_DDS
namespace {

// Blocks SIGINT/SIGTERM in every thread (DDS's threads inherit the mask) so they are
// received only by waiting for them here.
sigset_t block_stop_signals() {
  sigset_t set;
  sigemptyset(&set);
  sigaddset(&set, SIGINT);
  sigaddset(&set, SIGTERM);
  pthread_sigmask(SIG_BLOCK, &set, nullptr);
  return set;
}

// Waits for a stop signal, or `seconds` (<= 0: forever). Returns the signal or 0.
int wait_stop_signal(const sigset_t& set, double seconds) {
  for (;;) {
    if (seconds <= 0) {
      int sig = 0;
      if (sigwait(&set, &sig) == 0) return sig;
      continue;
    }
    timespec ts;
    ts.tv_sec = static_cast<time_t>(seconds);
    ts.tv_nsec = static_cast<long>((seconds - ts.tv_sec) * 1e9);
    const int sig = sigtimedwait(&set, nullptr, &ts);
    return sig > 0 ? sig : 0;
  }
}

}  // namespace
#endif

int run_node(int argc, char** argv) {
#if SMODP_HAVE_DDS
  CLI::App app{
      "The policy node: subscribes to the robot's cameras, joint states and task, publishes "
      "action chunks (trajectory_msgs/JointTrajectory and smodp_msgs/ActionChunk), a "
      "heartbeat and diagnostics. Stops cleanly on SIGINT/SIGTERM. Topics, QoS and "
      "tolerances: docs/dds.md.",
      "smodp node"};
  std::string model, config_path, task, kernel;
  int domain = -1;
  double duration = 0;
  bool verbose = false;
  int64_t seed = -1;
  app.add_option("--model,-m", model, ".smodp model file")->required()->check(CLI::ExistingFile);
  app.add_option("--config,-c", config_path, "node.json (default: the built-in defaults)")
      ->check(CLI::ExistingFile);
  app.add_option("--domain,-d", domain, "DDS domain id (overrides the config)");
  app.add_option("--task", task, "task to pursue before any task message arrives");
  app.add_option("--seed", seed, "chunk seed base for tasks given without a seed");
  app.add_option("--kernel", kernel, "auto, scalar, avx2, vnni or neon");
  app.add_option("--duration", duration, "stop after this many seconds (0: run until a signal)");
  app.add_flag("--verbose,-v", verbose, "log state changes and tasks to stderr");
  CLI11_PARSE(app, argc, argv);
  const sigset_t set = block_stop_signals();
  try {
    dds::NodeConfig cfg =
        config_path.empty() ? dds::default_node_config() : dds::load_node_config(config_path);
    if (domain >= 0) cfg.domain = domain;
    if (!task.empty()) cfg.default_task = task;
    if (seed >= 0) cfg.seed = static_cast<uint64_t>(seed);
    if (!kernel.empty()) cfg.kernel = kernel;
    cfg.verbose = cfg.verbose || verbose;
    dds::PolicyNode node(model, cfg);
    node.start();
    std::fprintf(stderr, "smodp node: serving %s on domain %d\n", model.c_str(), cfg.domain);
    const int sig = wait_stop_signal(set, duration);
    node.stop();
    const auto& s = node.stats();
    std::fprintf(stderr,
                 "smodp node: stopped%s%s: %llu chunks, %llu deadline misses, %llu dropped, "
                 "%llu malformed images, %llu malformed joint states, %llu unknown tasks\n",
                 sig ? " on " : "", sig ? strsignal(sig) : "",
                 static_cast<unsigned long long>(s.chunks.load()),
                 static_cast<unsigned long long>(s.deadline_misses.load()),
                 static_cast<unsigned long long>(s.dropped_observations.load()),
                 static_cast<unsigned long long>(s.malformed_images.load()),
                 static_cast<unsigned long long>(s.malformed_joint_states.load()),
                 static_cast<unsigned long long>(s.unknown_tasks.load()));
  } catch (const std::exception& e) {
    std::fprintf(stderr, "smodp node: error: %s\n", e.what());
    return 1;
  }
  return 0;
#else
  std::fprintf(stderr, "smodp node: this build has no DDS (configure with -DSMODP_WITH_DDS=ON)\n");
  return 2;
#endif
}

}  // namespace smodp::cli
