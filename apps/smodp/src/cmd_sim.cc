#include <CLI/CLI.hpp>
#include <cstdio>
#include <cstring>

#if SMODP_HAVE_SIM
#include "smodp/sim/bimanual_tasks.h"
#include "smodp/sim/collect.h"
#include "smodp/sim/tasks.h"
#endif

namespace smodp::cli {

#if SMODP_HAVE_SIM && SMODP_HAVE_DDS
int run_sim_serve(int argc, char** argv);  // cmd_node.cc
#endif

#if SMODP_HAVE_SIM
namespace {

int run_collect(CLI::App& app, int argc, char** argv) {
  sim::CollectOptions o;
  app.add_option("--robot", o.robot,
                 "single: the free-flying gripper of the LIBERO-like suites (LIBERO's layout); "
                 "bimanual: two 6-DoF arms facing each other (ALOHA's layout: "
                 "DIR/<task>/episode_<i>.hdf5, 14-D joint targets at 50 Hz, four cameras)")
      ->capture_default_str()
      ->check(CLI::IsMember({"single", "bimanual"}));
  app.add_option("--suite", o.suite,
                 "multi, long or ood for the single arm; bimanual for the bimanual robot "
                 "(default: multi, or bimanual with --robot bimanual)");
  app.add_option("--demos", o.demos_per_task, "demonstrations per task")->capture_default_str();
  app.add_option("--image-size", o.image_size, "camera resolution in pixels (64 or 128)")
      ->capture_default_str();
  app.add_option("--out", o.out_dir, "output directory")->required();
  app.add_option("--workers", o.workers, "worker processes (0: one per core)")
      ->capture_default_str();
  app.add_option("--seed", o.seed, "seed of the expert's motion noise")->capture_default_str();
  app.add_option("--expert-noise", o.expert_noise,
                 "std of the expert's motion noise (default: 0.05 of the single arm's action "
                 "range, 0.004 rad on the bimanual robot's joint targets)");
  app.add_option("--tasks", o.tasks, "task indices to collect (default: all)");
  app.add_option("--corrupt-labels", o.corrupt_labels,
                 "share of skill segments given another label (label-noise study)")
      ->check(CLI::Range(0.0, 1.0));
  app.add_option("--shift-boundaries", o.shift_boundaries,
                 "share of skill boundaries shifted by up to +-10 steps")
      ->check(CLI::Range(0.0, 1.0));
  bool quiet = false;
  app.add_flag("--quiet", quiet, "no progress bar");
  CLI11_PARSE(app, argc, argv);
  o.progress = !quiet;
  if (o.suite.empty()) o.suite = sim::default_suite(o.robot);
  const auto r = sim::collect(o);
  std::printf(
      "collected %d demos (%lld steps) of suite %s in %.1f s into %s (%d expert episodes "
      "replaced)\n",
      r.demos, static_cast<long long>(r.steps), o.suite.c_str(), r.seconds, o.out_dir.c_str(),
      r.expert_failures);
  return 0;
}

int run_tasks(CLI::App& app, int argc, char** argv) {
  std::string suite, robot = "single";
  app.add_option("--robot", robot, "single or bimanual (see sim collect --help)")
      ->capture_default_str()
      ->check(CLI::IsMember({"single", "bimanual"}));
  app.add_option("--suite", suite, "multi, long or ood; bimanual for the bimanual robot");
  CLI11_PARSE(app, argc, argv);
  if (suite.empty()) suite = sim::default_suite(robot);
  if (robot == "bimanual") {
    const auto b = sim::make_bimanual_suite(suite);
    for (size_t i = 0; i < b.tasks.size(); ++i) {
      std::printf("%2zu  %s  (%s)\n", i, b.tasks[i].instruction.c_str(), b.tasks[i].name.c_str());
      for (const auto& l : b.tasks[i].skill_labels()) std::printf("      - %s\n", l.c_str());
    }
    return 0;
  }
  const auto s = sim::make_suite(suite);
  for (size_t i = 0; i < s.tasks.size(); ++i) {
    std::printf("%2zu  %s\n", i, s.tasks[i].instruction.c_str());
    for (const auto& l : s.tasks[i].skill_labels()) std::printf("      - %s\n", l.c_str());
  }
  return 0;
}

}  // namespace
#endif

int run_sim(int argc, char** argv) {
#if SMODP_HAVE_SIM
  const char* usage =
      "usage: smodp sim <collect|tasks|serve> [options]\n"
      "  collect  scripted demonstrations (LIBERO's HDF5 layout; ALOHA's with --robot "
      "bimanual), annotations, task list\n"
      "  tasks    list a suite's tasks and their skills\n"
      "  serve    the simulated robot on DDS, driven by a policy node (smodp node)\n";
  if (argc < 2 || !std::strcmp(argv[1], "--help") || !std::strcmp(argv[1], "-h")) {
    std::printf("%s", usage);
    return argc < 2 ? 2 : 0;
  }
  const std::string sub = argv[1];
  try {
    if (sub == "collect") {
      CLI::App app{"Collect scripted demonstrations of a suite (parallel over cores).",
                   "smodp sim collect"};
      return run_collect(app, argc - 1, argv + 1);
    }
#if SMODP_HAVE_DDS
    if (sub == "serve") return run_sim_serve(argc - 1, argv + 1);
#endif
    if (sub == "tasks") {
      CLI::App app{"List the tasks of a suite.", "smodp sim tasks"};
      return run_tasks(app, argc - 1, argv + 1);
    }
  } catch (const std::exception& e) {
    std::fprintf(stderr, "smodp sim %s: error: %s\n", sub.c_str(), e.what());
    return 1;
  }
  std::fprintf(stderr, "smodp sim: unknown subcommand '%s'\n%s", sub.c_str(), usage);
  return 2;
#else
  std::fprintf(stderr,
               "smodp sim: this build has no simulator (configure with -DSMODP_BUILD_SIM=ON)\n");
  return 2;
#endif
}

}  // namespace smodp::cli
