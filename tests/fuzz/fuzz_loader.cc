// libFuzzer target: any byte string given to load_model (with and without checksums) and to
// peek_arena_bytes must give a status, never a crash, a leak or an out-of-bounds read.
// Build and run: docs/format.md §5.
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <vector>

#include "smodp/runtime/model.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  // The loader requires an 8-byte aligned base (as a mapping gives); a copy of exactly `size`
  // bytes keeps ASAN's bounds tight.
  std::vector<uint64_t> storage((size + 7) / 8 + 1);
  auto* bytes = reinterpret_cast<uint8_t*>(storage.data());
  if (size) std::memcpy(bytes, data, size);
  smodp::runtime::ModelView view;
  smodp::runtime::LoadOptions opts;
  for (bool verify : {false, true}) {
    opts.verify_checksums = verify;
    const auto s = smodp::runtime::load_model(bytes, size, &view, opts);
    if (s.ok()) {
      // A file that loads must be fully readable through the view.
      volatile uint64_t sink = 0;
      for (int i = 0; i < view.tensor_count(); ++i) {
        const auto t = view.tensor(i);
        sink += t.data[0] + t.data[t.data_bytes - 1];
        if (t.scales) sink += static_cast<uint64_t>(t.scales[t.shape[0] - 1]);
      }
      for (int i = 0; i < view.task_count(); ++i) sink += view.task(i).embedding[0] != 0.0f;
      for (int i = 0; i < view.skill_count(); ++i) sink += view.skill(i).embedding[0] != 0.0f;
      (void)sink;
    }
  }
  uint64_t arena = 0;
  smodp::runtime::peek_arena_bytes(bytes, size, &arena);
  return 0;
}
