#include "commands.h"

namespace smodp::cli {

// Declared here, defined in cmd_<name>.cc.
int run_init(int argc, char** argv);
int run_act(int argc, char** argv);
int run_bench(int argc, char** argv);
int run_train(int argc, char** argv);
int run_convert(int argc, char** argv);
int run_inspect(int argc, char** argv);
int run_verify(int argc, char** argv);
int run_annotate(int argc, char** argv);
int run_embed(int argc, char** argv);
int run_sim(int argc, char** argv);
int run_eval(int argc, char** argv);
int run_node(int argc, char** argv);
int run_demo(int argc, char** argv);
int run_profile(int argc, char** argv);

const Command* commands(int* count) {
  static const Command kCommands[] = {
      {"init", "write a randomly initialised checkpoint of a config", run_init},
      {"act", "sample one action chunk from a model file, printed as JSON", run_act},
      {"bench", "per-chunk latency of a model file against the machine's floor", run_bench},
      {"train", "train a policy from HDF5 demonstrations and skill annotations", run_train},
      {"convert", "convert a checkpoint into a .smodp model file (int8, plan, checksums)",
       run_convert},
      {"inspect", "describe a .smodp model file (sizes, plan, tasks, skills, provenance)",
       run_inspect},
      {"verify", "check a .smodp model file completely; exit 0 only if valid", run_verify},
      {"annotate", "segment demonstrations into skills with a vision-language model", run_annotate},
      {"embed", "text embeddings of skill labels and instructions from a sentence encoder",
       run_embed},
      {"sim", "the simulated robot: collect demonstrations, list tasks", run_sim},
      {"eval", "closed-loop success rate of a model on a simulated suite", run_eval},
      {"node", "the policy node: cameras and joint states in, action chunks out over DDS",
       run_node},
      {"demo", "the whole pipeline on the simulated robot, with a summary", run_demo},
      {"profile", "memory and latency per expert, timeline, routing by skill, with pictures",
       run_profile},
  };
  *count = static_cast<int>(sizeof(kCommands) / sizeof(kCommands[0]));
  return kCommands;
}

}  // namespace smodp::cli
