// Loading a .smodp model: a verified, zero-copy view of a byte span (typically a read-only
// mapping). Nothing is copied or allocated; the bytes must outlive the view.
#pragma once

#include <cstddef>
#include <cstdint>

#include "smodp/models/config.h"
#include "smodp/models/int4_layout.h"
#include "smodp/runtime/memory_plan.h"
#include "smodp/runtime/status.h"

namespace smodp::fb {
struct Model;
}

namespace smodp::runtime {

enum class TensorType : uint8_t { kF32 = 0, kI8 = 1, kI4 = 2 };

struct TensorRef {
  const char* name;
  TensorType type;
  int rank;
  int64_t shape[4];
  // F32: numel floats; I8: models/int8_layout.h, i8_data_bytes bytes; I4: models/int4_layout.h,
  // i4_data_bytes bytes.
  const uint8_t* data;
  size_t data_bytes;
  // I8: one per output channel (shape[0], not padded); I4: one per channel and group of 32
  // inputs in blocks of 16 channels (i4_scale_count, padding channels included); F32: null.
  const float* scales;
  uint32_t row_stride;  // I8: bytes per channel, round_up(in, 64); I4: 16 * ceil(in / 32)
  float max_abs_error;  // quantisation report (0 for F32)
  float rel_l2_error;

  const float* f32() const { return reinterpret_cast<const float*>(data); }
  const int8_t* i8() const { return reinterpret_cast<const int8_t*>(data); }
  bool quantized() const { return type == TensorType::kI8 || type == TensorType::kI4; }
  // Floats in `scales` (0 for F32).
  size_t scale_count() const {
    if (type == TensorType::kI8) return static_cast<size_t>(shape[0]);
    if (type == TensorType::kI4)
      return static_cast<size_t>(models::i4_scale_count(shape[0], shape[1]));
    return 0;
  }
};

struct TaskRef {
  const char* name;
  const char* instruction;
  const float* embedding;  // config().text_dim values
};

struct SkillRef {
  const char* label;
  const float* embedding;  // config().text_dim values, unit length
};

struct LoadOptions {
  bool verify_checksums = true;  // CRC of every segment and of the whole file
};

class ModelView {
 public:
  const models::ModelConfig& config() const { return config_; }
  const MemoryPlan& plan() const { return plan_; }
  uint64_t arena_bytes() const { return plan_.arena_bytes; }
  size_t file_bytes() const { return size_; }
  const uint8_t* file_data() const { return data_; }

  // Tensors are stored in tensor-list order (models::for_each_tensor), so index i of the
  // list is index i here.
  int tensor_count() const;
  TensorRef tensor(int index) const;
  int find_tensor(const char* name) const;  // -1 if absent

  int task_count() const;
  TaskRef task(int index) const;
  int find_task(const char* name) const;  // by name or instruction; -1 if absent
  int skill_count() const;
  SkillRef skill(int index) const;

  const fb::Model* flatbuffer() const { return root_; }
  bool checksums_verified() const { return checksums_verified_; }

 private:
  friend Status load_model(const void*, size_t, ModelView*, const LoadOptions&);
  const uint8_t* data_ = nullptr;
  size_t size_ = 0;
  const fb::Model* root_ = nullptr;
  models::ModelConfig config_;
  MemoryPlan plan_;
  bool checksums_verified_ = false;
};

// Verifies the FlatBuffer, the identifier, the format version, the config, every tensor's
// name, shape, dtype, size, alignment and values' bounds against the config, the stored
// plan against plan_memory(), and (by default) every checksum. Never crashes on bad bytes.
Status load_model(const void* data, size_t size, ModelView* out, const LoadOptions& opts = {});

// Reads only the arena size from the plan, with bounds checks but without verifying the
// rest, so a caller can size the arena before loading.
Status peek_arena_bytes(const void* data, size_t size, uint64_t* arena_bytes);

// CRC-32C of a whole .smodp file with the 4 bytes of Model.file_crc (at file offset
// `crc_offset`) taken as zero: what Model.file_crc stores. The converter uses the same function.
uint32_t file_crc32c(const void* data, size_t size, uint64_t crc_offset);

// 3: int4 weights (DType I4, models/int4_layout.h) may occur; 2: int8 weights in blocks of 16
// interleaved output channels (models/int8_layout.h); 1 stored them row by row. The runtime
// reads versions kMinFormatVersion..kFormatVersion, anything else is rejected: re-convert it.
// The converter writes the lowest version that holds the file's dtypes (3 only with an I4
// tensor), so float32 and int8 files stay readable by version-2 runtimes.
inline constexpr uint32_t kFormatVersion = 3;
inline constexpr uint32_t kMinFormatVersion = 2;

}  // namespace smodp::runtime
