#include <CLI/CLI.hpp>
#include <cstdio>

#include "smodp/converter/describe.h"
#include "smodp/runtime/model_file.h"

namespace smodp::cli {

int run_inspect(int argc, char** argv) {
  CLI::App app{
      "Describe a .smodp file: config, parameters, bytes per module and per (layer, "
      "expert), the arena plan, tasks, skills, provenance, quantisation report and "
      "checksum status.",
      "smodp inspect"};
  std::string path;
  bool as_json = false, tensors = false;
  app.add_option("model", path, "model file (.smodp)")->required();
  app.add_flag("--json", as_json, "print the report as JSON");
  app.add_flag("--tensors", tensors, "include the per-tensor table");
  CLI11_PARSE(app, argc, argv);
  try {
    runtime::ModelFile model;
    converter::DescribeOptions opts;
    opts.tensors = tensors;
    runtime::Status s = runtime::ModelFile::open(path.c_str(), &model);
    if (s.code == runtime::ErrorCode::kChecksumMismatch) {
      // A damaged payload is still worth describing, as long as the structure holds.
      opts.checksums = std::string("MISMATCH: ") + s.message;
      runtime::LoadOptions lo;
      lo.verify_checksums = false;
      s = runtime::ModelFile::open(path.c_str(), &model, lo);
    }
    if (!s.ok()) {
      std::fprintf(stderr, "smodp inspect: cannot be read: %s\n", s.message);
      return 1;
    }
    const auto report = converter::describe_model(model.view(), opts);
    if (as_json)
      std::printf("%s\n", report.dump(2).c_str());
    else
      std::printf("%s", converter::describe_text(report).c_str());
    return opts.checksums == "verified" ? 0 : 1;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "smodp inspect: error: %s\n", e.what());
    return 1;
  }
}

}  // namespace smodp::cli
