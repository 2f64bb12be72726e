// `smodp node`: the policy node on a DDS domain, until SIGINT or SIGTERM. The sim-over-DDS
// commands (`smodp sim serve`, `smodp eval --via-dds`) live here too: they are the robot side
// of the same interface.
#include <signal.h>

#include <CLI/CLI.hpp>
#include <algorithm>
#include <cstdio>
#include <cstring>
#include <ctime>
#include <fstream>

#if SMODP_HAVE_DDS
#include "smodp/dds/node.h"
#include "smodp/runtime/tools.h"
#endif
#if SMODP_HAVE_DDS && SMODP_HAVE_SIM
#include "smodp/sim/bimanual_tasks.h"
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
  double duration = 0, added_delay_ms = -1;
  bool verbose = false;
  int64_t seed = -1;
  app.add_option("--model,-m", model, ".smodp model file")->required()->check(CLI::ExistingFile);
  app.add_option("--config,-c", config_path, "node.json (default: the built-in defaults)")
      ->check(CLI::ExistingFile);
  app.add_option("--domain,-d", domain, "DDS domain id (overrides the config)");
  app.add_option("--task", task, "task to pursue before any task message arrives");
  app.add_option("--seed", seed, "chunk seed base for tasks given without a seed");
  app.add_option("--kernel", kernel, "auto, scalar, avx2, avxvnni, vnni or neon");
  app.add_option("--added-delay-ms", added_delay_ms,
                 "sleep this long after each inference (emulates slower compute; overrides the "
                 "config's added_delay_ms)");
  app.add_option("--duration", duration, "stop after this many seconds (0: run until a signal)");
  app.add_flag("--verbose,-v", verbose,
               "log state changes, tasks and rejected input to stderr (at most one line per "
               "second for each kind)");
  CLI11_PARSE(app, argc, argv);
  const sigset_t set = block_stop_signals();
  try {
    dds::NodeConfig cfg =
        config_path.empty() ? dds::default_node_config() : dds::load_node_config(config_path);
    if (domain >= 0) cfg.domain = domain;
    if (!task.empty()) cfg.default_task = task;
    if (seed >= 0) cfg.seed = static_cast<uint64_t>(seed);
    if (!kernel.empty()) cfg.kernel = kernel;
    if (added_delay_ms >= 0) cfg.added_delay_ms = added_delay_ms;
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

#if SMODP_HAVE_DDS && SMODP_HAVE_SIM
namespace {

void add_robot_choice(CLI::App& app, std::string* robot, std::string* suite) {
  app.add_option("--robot", *robot,
                 "single: the LIBERO-like gripper; bimanual: the two 6-DoF arms (cameras "
                 "rt/robot/<cam_high|cam_low|cam_left_wrist|cam_right_wrist>/image_raw and the "
                 "14 joints of sdk/config/node_bimanual.json; lockstep only)")
      ->capture_default_str()
      ->check(CLI::IsMember({"single", "bimanual"}));
  app.add_option("--suite", *suite,
                 "multi, long or ood for the single arm (default multi); bimanual for the "
                 "bimanual robot (its default)");
}

void add_robot_options(CLI::App& app, sim::DdsRobotOptions* r, sim::DdsEvalOptions* d) {
  app.add_option("--domain,-d", r->domain, "DDS domain id")->capture_default_str();
  app.add_option("--image-size", d->image_size,
                 "camera resolution (0: the model's with --model, else 128)");
  app.add_option("--encoding", r->encoding, "rgb8 or bgr8")->capture_default_str();
  app.add_option("--chunk-timeout", r->chunk_timeout,
                 "seconds before an unanswered observation is sent again")
      ->capture_default_str();
  app.add_option("--give-up", r->give_up, "seconds without any chunk before failing")
      ->capture_default_str();
  app.add_option("--node-timeout", r->node_timeout, "seconds to wait for a node")
      ->capture_default_str();
  app.add_flag("--verbose,-v", r->verbose, "log republished observations");
}

void add_realtime_options(CLI::App& app, sim::RealtimeOptions* r, std::string* merge) {
  app.add_option("--rate", r->rate_hz,
                 "run the controller in real time at this rate (Hz; needs --model): chunks are "
                 "executed by the SDK's scheduler while the next is computed (0: lockstep)")
      ->capture_default_str();
  app.add_option("--merge", *merge, "with --rate: replace, temporal_ensemble or blend")
      ->capture_default_str();
  app.add_option("--ensemble-k", r->ensemble_k, "temporal_ensemble weight exp(-k * i)")
      ->capture_default_str();
  app.add_option("--blend-steps", r->blend_steps, "blend: ticks of the cross-fade")
      ->capture_default_str();
  app.add_option("--threshold", r->threshold_actions,
                 "request the next chunk when this many actions remain (-1: horizon - n_exec)")
      ->capture_default_str();
}

void print_realtime_summary(const sim::DdsEvalResult& r) {
  double jerk = 0;
  long steps = 0, idle = 0, stale = 0;
  for (const auto& e : r.episodes) {
    jerk += e.mean_sq_jerk;
    steps += e.steps;
    idle += e.no_action_steps;
    stale += e.stale_chunks;
  }
  const double n = r.episodes.empty() ? 1.0 : static_cast<double>(r.episodes.size());
  std::printf(
      "real time %.1f Hz, %s: mean squared jerk %.1f m^2/s^6, %ld of %ld steps without "
      "an action, %ld stale chunks\n",
      r.realtime.rate_hz, sdk::to_string(r.realtime.merge), jerk / n, idle, steps, stale);
}

int print_dds_eval(const sim::DdsEvalResult& r, const std::string& json_out) {
  for (const auto& t : r.eval.tasks)
    std::printf("  %-58s %2d/%-2d\n", t.instruction.c_str(), t.successes, t.episodes);
  std::printf(
      "success rate %.3f (%d/%d episodes) via DDS, %.1f s, node inference %.2f ms, round trip "
      "%.2f ms per chunk (median), %d seed mismatches\n",
      r.eval.success_rate, r.eval.successes, r.eval.episodes, r.eval.seconds, r.eval.act_ms_median,
      r.round_trip_ms_median, r.seed_mismatches);
  if (r.realtime.rate_hz > 0) print_realtime_summary(r);
  if (!json_out.empty()) {
    std::ofstream f(json_out);
    f << r.to_json() << "\n";
    if (!f) throw std::runtime_error("cannot write " + json_out);
  }
  return 0;
}

}  // namespace

// `smodp eval --via-dds ...` (cmd_eval.cc hands over when it sees --via-dds).
int run_eval_via_dds(int argc, char** argv) {
  CLI::App app{
      "Closed-loop evaluation through a policy node: this process simulates the robot and "
      "publishes its cameras and joint states; whichever `smodp node` serves the domain "
      "plans. Chunk seeds equal the in-process eval's, so the results match it.",
      "smodp eval --via-dds"};
  sim::EvalOptions o;
  sim::DdsEvalOptions d;
  std::string json_out;
  bool via = false, quiet = false;
  app.add_flag("--via-dds", via, "run the policy in a node over DDS")->required();
  app.add_option("--model,-m", o.model,
                 "the node's .smodp (optional: fixes the camera resolution, checked early)")
      ->check(CLI::ExistingFile);
  std::string suite;
  add_robot_choice(app, &o.robot, &suite);
  app.add_option("--episodes", o.episodes, "episodes per task (initial states 0..N-1)")
      ->capture_default_str();
  app.add_option("--tasks", o.tasks, "task indices (default: all)");
  app.add_option("--seed", o.seed, "seed of the chunks' initial noise")->capture_default_str();
  app.add_option("--n-exec", o.n_exec, "actions executed per chunk (0: the chunk's)");
  app.add_option("--json", json_out, "write the results as JSON");
  app.add_flag("--quiet", quiet, "no progress line");
  add_robot_options(app, &d.robot, &d);
  std::string merge = "replace";
  add_realtime_options(app, &d.robot.realtime, &merge);
  CLI11_PARSE(app, argc, argv);
  if (!sdk::parse_merge_policy(merge, &d.robot.realtime.merge)) {
    std::fprintf(stderr,
                 "smodp eval: error: --merge must be replace, temporal_ensemble or blend\n");
    return 1;
  }
  o.progress = !quiet;
  o.suite = suite.empty() ? sim::default_suite(o.robot) : suite;
  try {
    return print_dds_eval(sim::evaluate_via_dds(o, d), json_out);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "smodp eval: error: %s\n", e.what());
    return 1;
  }
}

// `smodp sim serve` (cmd_sim.cc hands over).
int run_sim_serve(int argc, char** argv) {
  CLI::App app{
      "The simulated robot on DDS: publishes its cameras (sensor_msgs/Image) and joint "
      "states on the topics a real robot would, sends the task and executes the chunks a "
      "node publishes (receding horizon, lockstep). With --rate it streams in real time "
      "instead and reports observations that got no chunk.",
      "smodp sim serve"};
  sim::EvalOptions o;
  sim::DdsEvalOptions d;
  int task = -1, episode = 0;
  double rate = 0, duration = 60;
  std::string json_out;
  std::string suite;
  add_robot_choice(app, &o.robot, &suite);
  app.add_option("--task", task, "task index (default: every task)");
  app.add_option("--episode", episode, "first initial state")->capture_default_str();
  app.add_option("--episodes", o.episodes, "episodes per task")->capture_default_str();
  app.add_option("--seed", o.seed, "chunk seed (as smodp eval's --seed)")->capture_default_str();
  app.add_option("--model,-m", o.model, "the node's model, to render at its resolution")
      ->check(CLI::ExistingFile);
  app.add_option("--rate", rate, "stream observations at this rate (Hz) instead of lockstep");
  app.add_option("--duration", duration, "seconds to stream with --rate")->capture_default_str();
  app.add_option("--json", json_out, "write the results as JSON");
  add_robot_options(app, &d.robot, &d);
  o.episodes = 1;
  CLI11_PARSE(app, argc, argv);
  o.progress = true;
  o.suite = suite.empty() ? sim::default_suite(o.robot) : suite;
  if (task >= 0) o.tasks = {task};
  try {
    if (rate > 0 && o.robot == "bimanual")
      throw std::runtime_error(
          "--rate streams the single arm only; the bimanual robot runs "
          "lockstep (leave out --rate)");
    if (rate <= 0) {
      d.first_episode = episode;
      return print_dds_eval(sim::evaluate_via_dds(o, d), json_out);
    }
    sim::DdsRobot robot(d.robot);
    if (!robot.wait_for_node(d.robot.node_timeout))
      throw std::runtime_error("no node on domain " + std::to_string(d.robot.domain));
    const auto suite = sim::make_suite(o.suite);
    const int t = task >= 0 ? task : 0;
    sim::SimEnv env(suite.tasks.at(t), d.image_size > 0 ? d.image_size : 128);
    const auto s = robot.stream(env, suite, t, episode, rate, duration);
    const auto pct = runtime::percentile;
    std::printf(
        "streamed %lld observations at %.1f Hz for %.0f s: %lld chunks, %lld missing, %lld "
        "episodes\n",
        static_cast<long long>(s.observations), rate, duration, static_cast<long long>(s.chunks),
        static_cast<long long>(s.missing), static_cast<long long>(s.episodes));
    const std::pair<const char*, const std::vector<double>*> rows[] = {
        {"round trip (stamp -> chunk here)", &s.round_trip_ms},
        {"node (stamp -> chunk published)", &s.node_ms},
        {"preprocessing (all cameras)", &s.preprocess_ms},
        {"inference", &s.inference_ms}};
    for (const auto& r : rows)
      std::printf("  %-34s p50 %7.3f ms  p99 %7.3f ms  max %7.3f ms\n", r.first,
                  pct(*r.second, 0.5), pct(*r.second, 0.99), pct(*r.second, 1.0));
    return s.missing == 0 ? 0 : 3;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "smodp sim serve: error: %s\n", e.what());
    return 1;
  }
}
#endif

}  // namespace smodp::cli
