#include <CLI/CLI.hpp>
#include <algorithm>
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
  // The quantisation report the converter stored with each tensor.
  int n8 = 0, n4 = 0;
  double max_abs = 0.0, max_rel = 0.0, sum_rel = 0.0;
  for (int i = 0; i < view.tensor_count(); ++i) {
    const runtime::TensorRef t = view.tensor(i);
    if (!t.quantized()) continue;
    (t.type == runtime::TensorType::kI4 ? n4 : n8) += 1;
    max_abs = std::max(max_abs, static_cast<double>(t.max_abs_error));
    max_rel = std::max(max_rel, static_cast<double>(t.rel_l2_error));
    sum_rel += t.rel_l2_error;
  }
  if (n8 + n4 > 0)
    std::printf(
        "quantization: %d int8 and %d int4 tensors, max abs error %.4g, relative L2 error max "
        "%.4g mean %.4g\n",
        n8, n4, max_abs, max_rel, sum_rel / (n8 + n4));
  return 0;
}

}  // namespace smodp::cli
