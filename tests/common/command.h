// Runs a shell command line and captures its standard output: how the CLI tests run `smodp` the
// way a user does.
#pragma once

#include <sys/wait.h>

#include <cstdio>
#include <string>

namespace smodp::testing {

struct CommandResult {
  int status = -1;  // the exit status; -1 if the command did not exit normally
  std::string out;  // what it wrote to stdout
};

inline CommandResult run_command(const std::string& command_line) {
  CommandResult r;
  FILE* p = popen(command_line.c_str(), "r");
  if (!p) return r;
  char buf[4096];
  size_t n;
  while ((n = fread(buf, 1, sizeof(buf), p)) > 0) r.out.append(buf, n);
  const int st = pclose(p);
  r.status = WIFEXITED(st) ? WEXITSTATUS(st) : -1;
  return r;
}

}  // namespace smodp::testing
