#include <CLI/CLI.hpp>
#include <cstdio>
#include <fstream>

#if SMODP_HAVE_SIM
#include "smodp/sim/bimanual_tasks.h"
#include "smodp/sim/eval.h"
#endif

namespace smodp::cli {

#if SMODP_HAVE_SIM && SMODP_HAVE_DDS
int run_eval_via_dds(int argc, char** argv);  // cmd_node.cc
#endif

int run_eval(int argc, char** argv) {
#if SMODP_HAVE_SIM && SMODP_HAVE_DDS
  bool via_dds_requested = false;
  for (int i = 1; i < argc; ++i)
    via_dds_requested = via_dds_requested || argv[i] == std::string("--via-dds");
  if (via_dds_requested) return run_eval_via_dds(argc, argv);
#endif
#if SMODP_HAVE_SIM
  CLI::App app{
      "Closed-loop evaluation: runs the policy on the simulated robot from the suite's "
      "fixed initial states (receding horizon, parallel episodes) and reports the "
      "success rate per task and overall.",
      "smodp eval"};
  sim::EvalOptions o;
  std::string json_out;
  bool quiet = false;
  app.add_option("--model,-m", o.model, ".smodp model file")->required()->check(CLI::ExistingFile);
  std::string suite;
  app.add_option("--robot", o.robot,
                 "single: the LIBERO-like gripper (7-D actions, 2 views); bimanual: the two "
                 "6-DoF arms (14-D joint targets at 50 Hz, 4 views fed as cam_high, cam_low, "
                 "cam_left_wrist, cam_right_wrist, qpos as proprio)")
      ->capture_default_str()
      ->check(CLI::IsMember({"single", "bimanual"}));
  app.add_option("--suite", suite,
                 "multi, long or ood for the single arm (default multi); bimanual for the "
                 "bimanual robot (its default)");
  app.add_option("--episodes", o.episodes, "episodes per task (initial states 0..N-1, N <= 50)")
      ->capture_default_str();
  app.add_flag("--training-states", o.training_states,
               "run from the states sim collect records demonstrations from (50, 51, ...) "
               "instead of the evaluation states: tells memorisation from generalisation");
  app.add_option("--tasks", o.tasks, "task indices (default: all)");
  app.add_option("--workers", o.workers, "parallel episode processes (0: one per core)")
      ->capture_default_str();
  app.add_flag("--fp32", o.fp32, "require a float32 (--quantize none) model");
  app.add_option("--kernel", o.kernel, "auto, scalar, avx2, avxvnni, vnni or neon")
      ->capture_default_str();
  app.add_option("--seed", o.seed, "seed of the chunks' initial noise")->capture_default_str();
  app.add_option("--n-exec", o.n_exec, "actions executed per chunk (0: the model's)");
  app.add_flag("--goal-by-goal", o.goal_by_goal,
               "condition the policy on one goal at a time, the first not yet satisfied, as its "
               "one-goal task (\"put the X on the Y\"), instead of the whole instruction: runs "
               "`long` tasks with a model trained on `multi`");
  app.add_option("--json", json_out, "write the results as JSON (success_rate first)");
  app.add_option("--contact-sheet", o.contact_sheet,
                 "PNG of a few episodes' frames with the predicted skill");
  app.add_option("--sheet-episodes", o.sheet_episodes, "episodes on the contact sheet")
      ->capture_default_str();
  app.add_flag("--quiet", quiet, "no progress line");
#if SMODP_HAVE_DDS
  bool via_dds = false;  // handled above; declared so that --help lists it
  app.add_flag("--via-dds", via_dds,
               "simulate the robot here and let a `smodp node` plan over DDS (its own options: "
               "smodp eval --via-dds --help)");
#endif
  CLI11_PARSE(app, argc, argv);
  o.progress = !quiet;
  o.suite = suite.empty() ? sim::default_suite(o.robot) : suite;
  try {
    const auto r = sim::evaluate(o);
    for (const auto& t : r.tasks) {
      std::printf("  %-58s %2d/%-2d", t.instruction.c_str(), t.successes, t.episodes);
      if (t.goals_per_episode > 1)
        std::printf("  goals %d/%d", t.goals_reached, t.goals_per_episode * t.episodes);
      std::printf("\n");
    }
    std::printf("success rate %.3f (%d/%d episodes), %.1f s, policy %.2f ms per chunk (median)\n",
                r.success_rate, r.successes, r.episodes, r.seconds, r.act_ms_median);
    if (r.goals > r.episodes)  // tasks of several pick-and-place steps: how far episodes got
      std::printf("goals reached %d/%d (%.1f%%)\n", r.goals_reached, r.goals,
                  100.0 * r.goals_reached / r.goals);
    if (!json_out.empty()) {
      std::ofstream f(json_out);
      f << r.to_json() << "\n";
      if (!f) throw std::runtime_error("cannot write " + json_out);
    }
  } catch (const std::exception& e) {
    std::fprintf(stderr, "smodp eval: error: %s\n", e.what());
    return 1;
  }
  return 0;
#else
  std::fprintf(stderr,
               "smodp eval: this build has no simulator (configure with -DSMODP_BUILD_SIM=ON)\n");
  return 2;
#endif
}

}  // namespace smodp::cli
