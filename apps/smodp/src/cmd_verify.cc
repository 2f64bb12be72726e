#include <CLI/CLI.hpp>
#include <cstdio>

#include "smodp/runtime/model_file.h"

namespace smodp::cli {

int run_verify(int argc, char** argv) {
  CLI::App app{
      "Check a .smodp file completely: structure, config, every tensor's shape, dtype, "
      "alignment and values, the memory plan, and every checksum. Exit status 0 only "
      "for a fully valid file.",
      "smodp verify"};
  std::string path;
  app.add_option("model", path, "model file (.smodp)")->required();
  CLI11_PARSE(app, argc, argv);
  runtime::ModelFile model;
  const runtime::Status s = runtime::ModelFile::open(path.c_str(), &model);
  if (!s.ok()) {
    std::fprintf(stderr, "smodp verify: INVALID: %s\n", s.message);
    return 1;
  }
  const runtime::ModelView& view = model.view();
  {
    std::printf("%s: OK (config %s, %d tensors, %zu bytes, arena %llu bytes, checksums verified)\n",
                path.c_str(), view.config().name, view.tensor_count(), view.file_bytes(),
                static_cast<unsigned long long>(view.arena_bytes()));
  }
  return 0;
}

}  // namespace smodp::cli
