#include <cstdio>
#include <cstring>

#include "commands.h"

namespace {

void usage(FILE* out) {
  std::fprintf(out,
               "smodp — train, convert, run and profile SMoDP policies\n\n"
               "usage: smodp <command> [options]   (smodp <command> --help for its options)\n\n"
               "commands:\n");
  int n = 0;
  const smodp::cli::Command* cmds = smodp::cli::commands(&n);
  for (int i = 0; i < n; ++i) std::fprintf(out, "  %-10s %s\n", cmds[i].name, cmds[i].summary);
}

}  // namespace

int main(int argc, char** argv) {
  if (argc < 2 || !std::strcmp(argv[1], "--help") || !std::strcmp(argv[1], "-h") ||
      !std::strcmp(argv[1], "help")) {
    usage(stdout);
    return argc < 2 ? 2 : 0;
  }
  if (!std::strcmp(argv[1], "--version")) {
    std::printf("smodp %s\n", SMODP_TOOL_VERSION);
    return 0;
  }
  int n = 0;
  const smodp::cli::Command* cmds = smodp::cli::commands(&n);
  for (int i = 0; i < n; ++i)
    if (!std::strcmp(argv[1], cmds[i].name)) return cmds[i].run(argc - 1, argv + 1);
  std::fprintf(stderr, "smodp: unknown command '%s'\n\n", argv[1]);
  usage(stderr);
  return 2;
}
