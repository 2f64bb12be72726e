#include "commands.h"

namespace smodp::cli {

// Declared here, defined in cmd_<name>.cc.
int run_init(int argc, char** argv);

const Command* commands(int* count) {
  static const Command kCommands[] = {
      {"init", "write a randomly initialised checkpoint of a config", run_init},
  };
  *count = static_cast<int>(sizeof(kCommands) / sizeof(kCommands[0]));
  return kCommands;
}

}  // namespace smodp::cli
