// The subcommands of the `smodp` command-line tool. Each takes the arguments after its name
// (argv[0] is the subcommand) and returns the process exit code.
#pragma once

namespace smodp::cli {

struct Command {
  const char* name;
  const char* summary;
  int (*run)(int argc, char** argv);
};

// Every command compiled into this build, in the order `smodp --help` lists them.
const Command* commands(int* count);

}  // namespace smodp::cli
