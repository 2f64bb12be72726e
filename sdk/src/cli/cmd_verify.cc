#include <CLI/CLI.hpp>
#include <cstdio>

#include "smodp/converter/mapped_file.h"
#include "smodp/runtime/model.h"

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
  try {
    const converter::MappedFile f(path);
    runtime::ModelView view;
    const runtime::Status s = runtime::load_model(f.data(), f.size(), &view);
    if (!s.ok()) {
      std::fprintf(stderr, "smodp verify: %s: INVALID (%s): %s\n", path.c_str(),
                   runtime::to_string(s.code), s.message);
      return 1;
    }
    std::printf("%s: OK (config %s, %d tensors, %zu bytes, arena %llu bytes, checksums verified)\n",
                path.c_str(), view.config().name, view.tensor_count(), view.file_bytes(),
                static_cast<unsigned long long>(view.arena_bytes()));
  } catch (const std::exception& e) {
    std::fprintf(stderr, "smodp verify: error: %s\n", e.what());
    return 1;
  }
  return 0;
}

}  // namespace smodp::cli
