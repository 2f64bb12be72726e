// The .smodp loader: every byte the executor will touch is checked here, once, so the hot
// path can trust the view without re-checking bounds. No exceptions, no heap.
#include <cstdio>
#include <cstring>

#include "loader_config.h"
#include "smodp/fb/smodp_model_generated.h"
#include "smodp/models/crc32c.h"
#include "smodp/models/int4_layout.h"
#include "smodp/models/int8_layout.h"
#include "smodp/models/tensors.h"
#include "smodp/runtime/model.h"

namespace smodp::runtime {
namespace {

constexpr uint64_t kDataAlignment = 64;
constexpr size_t kBaseAlignment = 8;  // FlatBuffers reads 8-byte scalars in place
constexpr uint32_t kMaxDepth = 8;     // Model -> plan -> buffers -> PlanBuffer is the deepest
constexpr uint32_t kMaxTables = 1u << 20;

bool is_finite_bits(const uint8_t* p) {
  uint32_t u;
  std::memcpy(&u, p, 4);
  return (u & 0x7f800000u) != 0x7f800000u;
}

// Index of the first non-finite float in n floats at p, or -1.
int64_t first_non_finite(const uint8_t* p, uint64_t n) {
  for (uint64_t i = 0; i < n; ++i)
    if (!is_finite_bits(p + 4 * i)) return static_cast<int64_t>(i);
  return -1;
}

// "[64, 32]"; a rank above 4 is shown as "rank N".
void format_shape(const int64_t* dims, int rank, char* buf, size_t len) {
  if (rank > models::kMaxRank) {
    std::snprintf(buf, len, "of rank %d", rank);
    return;
  }
  size_t at = static_cast<size_t>(std::snprintf(buf, len, "["));
  for (int i = 0; i < rank && at < len; ++i)
    at += static_cast<size_t>(std::snprintf(buf + at, len - at, "%s%lld", i ? ", " : "",
                                            static_cast<long long>(dims[i])));
  if (at < len) std::snprintf(buf + at, len - at, "]");
}

uint64_t offset_in_file(const void* base, const void* p) {
  return static_cast<uint64_t>(static_cast<const uint8_t*>(p) - static_cast<const uint8_t*>(base));
}

struct TensorCheck {
  const uint8_t* base;
  const flatbuffers::Vector<flatbuffers::Offset<fb::Tensor>>* tensors;
  bool verify_checksums;
  uint32_t format_version;
  uint32_t index = 0;
  Status status;

  void check(const models::TensorSpec& spec) {
    if (!status.ok()) return;
    status = check_one(spec);
    ++index;
  }

  Status check_one(const models::TensorSpec& spec) const {
    const uint32_t n = tensors ? tensors->size() : 0;
    if (index >= n)
      return Status::Error(ErrorCode::kCorruptModel,
                           "the file has %u tensors; the config needs more, starting with '%s'", n,
                           spec.name);
    const fb::Tensor* t = tensors->Get(index);
    const char* name = t->name()->c_str();
    if (std::strcmp(name, spec.name) != 0)
      return Status::Error(ErrorCode::kCorruptModel, "tensor %u is '%.64s', the config needs '%s'",
                           index, name, spec.name);
    const auto* shape = t->shape();
    // The verifier only checks a vector's length prefix for 4-byte alignment; int64 elements
    // must be 8-byte aligned to be read in place on every target.
    if (shape && offset_in_file(base, shape->data()) % 8 != 0)
      return Status::Error(ErrorCode::kCorruptModel, "tensor '%s': shape vector is misaligned",
                           spec.name);
    bool same = shape && shape->size() == static_cast<uint32_t>(spec.rank);
    for (int i = 0; same && i < spec.rank; ++i) same = shape->Get(i) == spec.shape[i];
    if (!same) {
      char want[96], got[96];
      format_shape(spec.shape, spec.rank, want, sizeof(want));
      if (shape) {
        int64_t dims[models::kMaxRank] = {0, 0, 0, 0};
        const uint32_t r = shape->size() < 4 ? shape->size() : 4;
        for (uint32_t i = 0; i < r; ++i) dims[i] = shape->Get(i);
        format_shape(dims, static_cast<int>(shape->size()), got, sizeof(got));
      } else {
        std::snprintf(got, sizeof(got), "none");
      }
      return Status::Error(ErrorCode::kCorruptModel,
                           "tensor '%s': stored shape %s, the config needs %s", spec.name, got,
                           want);
    }
    const auto* data = t->data();
    if (!data) return Status::Error(ErrorCode::kCorruptModel, "tensor '%s' has no data", spec.name);
    const uint64_t off = offset_in_file(base, data->data());
    if (off % kDataAlignment != 0)
      return Status::Error(ErrorCode::kCorruptModel,
                           "tensor '%s': data at file offset %llu is not %llu-byte aligned",
                           spec.name, static_cast<unsigned long long>(off),
                           static_cast<unsigned long long>(kDataAlignment));
    const bool quantized = t->dtype() == fb::DType::I8 || t->dtype() == fb::DType::I4;
    if (quantized && spec.role != models::TensorRole::kLinearWeight)
      return Status::Error(
          ErrorCode::kCorruptModel, "tensor '%s' is %s but only linear weights may be (it is a %s)",
          spec.name, t->dtype() == fb::DType::I8 ? "int8" : "int4", models::to_string(spec.role));
    Status st;
    if (t->dtype() == fb::DType::F32) {
      st = check_f32(spec, t, off);
    } else if (t->dtype() == fb::DType::I8) {
      st = check_i8(spec, t, off);
    } else if (t->dtype() == fb::DType::I4) {
      if (format_version < 3)
        return Status::Error(ErrorCode::kCorruptModel,
                             "tensor '%s' is int4, which needs format version 3; the file says %u",
                             spec.name, format_version);
      st = check_i4(spec, t, off);
    } else {
      return Status::Error(ErrorCode::kCorruptModel, "tensor '%s': unknown dtype %d", spec.name,
                           static_cast<int>(t->dtype()));
    }
    if (!st.ok()) return st;
    if (!(t->max_abs_error() >= 0.0f) || !(t->rel_l2_error() >= 0.0f))
      return Status::Error(ErrorCode::kCorruptModel,
                           "tensor '%s': quantisation report holds a negative or NaN error",
                           spec.name);
    return Status::Ok();
  }

  Status check_f32(const models::TensorSpec& spec, const fb::Tensor* t, uint64_t off) const {
    const auto* data = t->data();
    const auto* scales = t->scales();
    const uint64_t bytes = data->size();
    const uint64_t numel = static_cast<uint64_t>(spec.numel());
    if (numel > bytes / 4 || numel * 4 != bytes)
      return Status::Error(ErrorCode::kCorruptModel,
                           "tensor '%s' (f32): %llu data bytes, expected %llu (offset %llu)",
                           spec.name, static_cast<unsigned long long>(bytes),
                           static_cast<unsigned long long>(numel) * 4ull,
                           static_cast<unsigned long long>(off));
    if (scales && scales->size() != 0)
      return Status::Error(ErrorCode::kCorruptModel, "tensor '%s' (f32) carries scales", spec.name);
    if (verify_checksums) {
      Status s = check_crc(spec.name, "data", data->data(), bytes, t->data_crc());
      if (!s.ok()) return s;
      if (t->scales_crc() != 0)
        return Status::Error(ErrorCode::kChecksumMismatch,
                             "tensor '%s': scales CRC is 0x%08x but the tensor has no scales",
                             spec.name, t->scales_crc());
    }
    const int64_t bad = first_non_finite(data->data(), numel);
    if (bad >= 0)
      return Status::Error(ErrorCode::kCorruptModel,
                           "tensor '%s': value %lld is not finite (file offset %llu)", spec.name,
                           static_cast<long long>(bad),
                           static_cast<unsigned long long>(off + 4 * static_cast<uint64_t>(bad)));
    return Status::Ok();
  }

  // What int8 and int4 weights share: data of round_up(out, 16) channels of `stride` (> 0)
  // bytes, `n_scales` scales, then the CRCs of both.
  Status check_quantized_sizes(const models::TensorSpec& spec, const fb::Tensor* t,
                               const char* kind, uint64_t stride, uint64_t n_scales) const {
    const uint64_t bytes = t->data()->size();
    const uint64_t out = static_cast<uint64_t>(spec.shape[0]);
    // Channels are stored in whole blocks of 16 (models/int8_layout.h, int4_layout.h).
    const uint64_t channels = static_cast<uint64_t>(models::i8_padded_channels(spec.shape[0]));
    if (channels > bytes / stride || channels * stride != bytes)
      return Status::Error(ErrorCode::kCorruptModel,
                           "tensor '%s' (%s): %llu data bytes, expected %llu channels (%llu "
                           "rounded up to 16) x %llu",
                           spec.name, kind, static_cast<unsigned long long>(bytes),
                           static_cast<unsigned long long>(channels),
                           static_cast<unsigned long long>(out),
                           static_cast<unsigned long long>(stride));
    const auto* scales = t->scales();
    if (!scales || scales->size() != n_scales)
      return Status::Error(ErrorCode::kCorruptModel, "tensor '%s' (%s): %u scales, expected %llu",
                           spec.name, kind, scales ? scales->size() : 0u,
                           static_cast<unsigned long long>(n_scales));
    if (!verify_checksums) return Status::Ok();
    Status s = check_crc(spec.name, "data", t->data()->data(), bytes, t->data_crc());
    if (!s.ok()) return s;
    return check_crc(spec.name, "scales", reinterpret_cast<const uint8_t*>(scales->data()),
                     n_scales * 4, t->scales_crc());
  }

  // int8: one finite positive scale per row.
  Status check_row_scales(const models::TensorSpec& spec, const fb::Tensor* t) const {
    const auto* sb = reinterpret_cast<const uint8_t*>(t->scales()->data());
    for (uint64_t r = 0; r < t->scales()->size(); ++r) {
      float sc;
      std::memcpy(&sc, sb + 4 * r, 4);
      if (!is_finite_bits(sb + 4 * r) || !(sc > 0.0f))
        return Status::Error(ErrorCode::kCorruptModel,
                             "tensor '%s': scale of row %llu is not a finite positive number",
                             spec.name, static_cast<unsigned long long>(r));
    }
    return Status::Ok();
  }

  Status check_i8(const models::TensorSpec& spec, const fb::Tensor* t, uint64_t off) const {
    const uint64_t out = static_cast<uint64_t>(spec.shape[0]);
    const uint64_t in = static_cast<uint64_t>(spec.shape[1]);
    const uint64_t stride = t->row_stride();
    if (stride < in || stride % kDataAlignment != 0 || stride == 0)
      return Status::Error(ErrorCode::kCorruptModel,
                           "tensor '%s' (int8): row_stride %llu must be a multiple of %llu and "
                           ">= %llu",
                           spec.name, static_cast<unsigned long long>(stride),
                           static_cast<unsigned long long>(kDataAlignment),
                           static_cast<unsigned long long>(in));
    Status s = check_quantized_sizes(spec, t, "int8", stride, out);
    if (!s.ok()) return s;
    s = check_row_scales(spec, t);
    if (!s.ok()) return s;
    // Every byte in storage order: block, group of 4 inputs, channel, input.
    const uint8_t* data = t->data()->data();
    const uint8_t* p = data;
    const uint64_t channels = t->data()->size() / stride;
    for (uint64_t b = 0; b < channels / models::kI8ChannelBlock; ++b)
      for (uint64_t g = 0; g < stride / models::kI8InputGroup; ++g)
        for (uint64_t c = 0; c < models::kI8ChannelBlock; ++c)
          for (uint64_t k = 0; k < models::kI8InputGroup; ++k, ++p) {
            const uint64_t o = b * models::kI8ChannelBlock + c;
            const uint64_t i = g * models::kI8InputGroup + k;
            const bool weight = o < out && i < in;
            if (weight ? *p == 0x80u : *p != 0u)
              return Status::Error(
                  ErrorCode::kCorruptModel,
                  "tensor '%s': weight %llu of channel %llu is %s (file offset %llu)", spec.name,
                  static_cast<unsigned long long>(i), static_cast<unsigned long long>(o),
                  weight ? "-128, outside [-127, 127]" : "padding that is not zero",
                  static_cast<unsigned long long>(off + (p - data)));
          }
    return Status::Ok();
  }

  Status check_i4(const models::TensorSpec& spec, const fb::Tensor* t, uint64_t off) const {
    const int64_t out = spec.shape[0], in = spec.shape[1];
    const uint64_t stride = t->row_stride();
    if (stride != models::i4_row_stride(in))
      return Status::Error(ErrorCode::kCorruptModel,
                           "tensor '%s' (int4): row_stride %llu, expected %u (16 bytes per group "
                           "of %d inputs, %lld inputs)",
                           spec.name, static_cast<unsigned long long>(stride),
                           models::i4_row_stride(in), models::kI4Group, static_cast<long long>(in));
    Status s = check_quantized_sizes(spec, t, "int4", stride, models::i4_scale_count(out, in));
    if (!s.ok()) return s;
    // Scales in blocks: channel o's are at i4_scale_index; check them in storage order.
    const int64_t groups = models::i4_groups(in);
    const auto* sb = reinterpret_cast<const uint8_t*>(t->scales()->data());
    for (uint64_t k = 0; k < t->scales()->size(); ++k) {
      const int64_t o = static_cast<int64_t>(k) / (16 * groups) * 16 + static_cast<int64_t>(k) % 16;
      float sc;
      std::memcpy(&sc, sb + 4 * k, 4);
      const bool ok = o < out ? is_finite_bits(sb + 4 * k) && sc > 0.0f : sc == 0.0f;
      if (!ok)
        return Status::Error(
            ErrorCode::kCorruptModel, "tensor '%s': scale of channel %lld, group %lld is %s",
            spec.name, static_cast<long long>(o),
            static_cast<long long>(static_cast<int64_t>(k) / 16 % groups),
            o < out ? "not a finite positive number" : "of a padding channel and not zero");
    }
    return check_i4_values(spec, t->data()->data(), t->data()->size(), stride, off);
  }

  // Every nibble in storage order: block, vector of 8 inputs, channel, input.
  Status check_i4_values(const models::TensorSpec& spec, const uint8_t* data, uint64_t bytes,
                         uint64_t stride, uint64_t off) const {
    const uint64_t out = static_cast<uint64_t>(spec.shape[0]);
    const uint64_t in = static_cast<uint64_t>(spec.shape[1]);
    const uint8_t* p = data;
    for (uint64_t b = 0; b < bytes / (16 * stride); ++b)
      for (uint64_t v = 0; v < stride / 4; ++v)
        for (uint64_t c = 0; c < 16; ++c)
          for (uint64_t k = 0; k < 4; ++k, ++p)
            for (uint64_t half = 0; half < 2; ++half) {
              const uint64_t o = b * 16 + c, i = 8 * v + 4 * half + k;
              const unsigned nib = half ? *p >> 4 : *p & 0x0fu;
              const bool weight = o < out && i < in;
              if (weight ? nib == 0x8u : nib != 0u)
                return Status::Error(
                    ErrorCode::kCorruptModel,
                    "tensor '%s': weight %llu of channel %llu is %s (file offset %llu)", spec.name,
                    static_cast<unsigned long long>(i), static_cast<unsigned long long>(o),
                    weight ? "-8, outside [-7, 7]" : "padding that is not zero",
                    static_cast<unsigned long long>(off + (p - data)));
            }
    return Status::Ok();
  }

  Status check_crc(const char* name, const char* what, const uint8_t* p, uint64_t n,
                   uint32_t stored) const {
    const uint32_t got = models::crc32c(0, p, n);
    if (got == stored) return Status::Ok();
    return Status::Error(ErrorCode::kChecksumMismatch,
                         "tensor '%s': %s CRC-32C mismatch (stored 0x%08x, computed 0x%08x, file "
                         "offset %llu, %llu bytes)",
                         name, what, stored, got,
                         static_cast<unsigned long long>(offset_in_file(base, p)),
                         static_cast<unsigned long long>(n));
  }
};

Status check_embedding(const flatbuffers::Vector<float>* e, int dim, const char* kind,
                       uint32_t index, bool unit) {
  if (!e || e->size() != static_cast<uint32_t>(dim))
    return Status::Error(ErrorCode::kCorruptModel, "%s %u: embedding has %u values, text_dim is %d",
                         kind, index, e ? e->size() : 0u, dim);
  const auto* p = reinterpret_cast<const uint8_t*>(e->data());
  if (first_non_finite(p, e->size()) >= 0)
    return Status::Error(ErrorCode::kCorruptModel, "%s %u: embedding holds a non-finite value",
                         kind, index);
  if (unit) {
    double sq = 0.0;
    for (uint32_t i = 0; i < e->size(); ++i) sq += static_cast<double>(e->Get(i)) * e->Get(i);
    if (sq < 0.998 || sq > 1.002)
      return Status::Error(ErrorCode::kCorruptModel,
                           "%s %u: embedding is not unit length (squared norm %.4f)", kind, index,
                           sq);
  }
  return Status::Ok();
}

Status check_tables(const fb::Model* m, int dim) {
  if (const auto* tasks = m->tasks()) {
    for (uint32_t i = 0; i < tasks->size(); ++i) {
      const fb::Task* t = tasks->Get(i);
      if (!t->name() || t->name()->size() == 0 || !t->instruction())
        return Status::Error(ErrorCode::kCorruptModel, "task %u has no name or instruction", i);
      Status s = check_embedding(t->embedding(), dim, "task", i, false);
      if (!s.ok()) return s;
    }
  }
  if (const auto* skills = m->skills()) {
    for (uint32_t i = 0; i < skills->size(); ++i) {
      const fb::Skill* k = skills->Get(i);
      if (!k->label() || k->label()->size() == 0)
        return Status::Error(ErrorCode::kCorruptModel, "skill %u has no label", i);
      Status s = check_embedding(k->embedding(), dim, "skill", i, true);
      if (!s.ok()) return s;
    }
  }
  return Status::Ok();
}

// Where the 4 bytes of Model.file_crc are, as a file offset; 0 if the field is absent.
uint64_t file_crc_offset(const uint8_t* base, const fb::Model* m) {
  const auto* table = reinterpret_cast<const flatbuffers::Table*>(m);
  const flatbuffers::voffset_t fo = table->GetOptionalFieldOffset(fb::Model::VT_FILE_CRC);
  if (fo == 0) return 0;
  return offset_in_file(base, reinterpret_cast<const uint8_t*>(m) + fo);
}

const char* printable_id(const uint8_t* p, char* buf) {
  for (int i = 0; i < 4; ++i)
    buf[i] = (p[i] >= 0x20 && p[i] < 0x7f) ? static_cast<char>(p[i]) : '?';
  buf[4] = '\0';
  return buf;
}

}  // namespace

uint32_t file_crc32c(const void* data, size_t size, uint64_t crc_offset) {
  const auto* p = static_cast<const uint8_t*>(data);
  const uint8_t zeros[4] = {0, 0, 0, 0};
  uint32_t c = models::crc32c(0, p, crc_offset);
  c = models::crc32c(c, zeros, 4);
  return models::crc32c(c, p + crc_offset + 4, size - crc_offset - 4);
}

Status load_model(const void* data, size_t size, ModelView* out, const LoadOptions& opts) {
  if (!data || !out) return Status::Error(ErrorCode::kInvalidArgument, "load_model: null argument");
  if (reinterpret_cast<uintptr_t>(data) % kBaseAlignment != 0)
    return Status::Error(ErrorCode::kInvalidArgument,
                         "load_model: the model bytes must start at an %zu-byte aligned address "
                         "(use a memory mapping or an aligned buffer)",
                         kBaseAlignment);
  *out = ModelView();
  const auto* base = static_cast<const uint8_t*>(data);
  if (size < 8)
    return Status::Error(ErrorCode::kCorruptModel, "file is %zu bytes, too small for a .smodp",
                         size);
  if (size >= FLATBUFFERS_MAX_BUFFER_SIZE)
    return Status::Error(ErrorCode::kUnsupportedModel,
                         "file is %zu bytes, the format's limit is %zu", size,
                         static_cast<size_t>(FLATBUFFERS_MAX_BUFFER_SIZE) - 1);
  if (!fb::ModelBufferHasIdentifier(base)) {
    char id[5];
    return Status::Error(ErrorCode::kCorruptModel,
                         "not a .smodp file: identifier '%s', expected '%s'",
                         printable_id(base + 4, id), fb::ModelIdentifier());
  }
  uint32_t root_off;
  std::memcpy(&root_off, base, 4);
  if (root_off >= size)
    return Status::Error(ErrorCode::kCorruptModel,
                         "root table offset %u is past the end of the %zu-byte file (truncated?)",
                         root_off, size);
  flatbuffers::Verifier::Options vo;
  vo.max_depth = kMaxDepth;
  vo.max_tables = kMaxTables;
  vo.check_alignment = true;
  flatbuffers::Verifier verifier(base, size, vo);
  if (!fb::VerifyModelBuffer(verifier))
    return Status::Error(ErrorCode::kCorruptModel,
                         "FlatBuffer verification failed: an offset, length or alignment is out of "
                         "bounds of the %zu-byte file (truncated or damaged)",
                         size);
  const fb::Model* m = fb::GetModel(base);
  if (m->format_version() < kMinFormatVersion || m->format_version() > kFormatVersion)
    return Status::Error(ErrorCode::kUnsupportedModel,
                         "format version %u, this runtime reads versions %u to %u: re-convert the "
                         "checkpoint with this version's smodp convert (version 2 changed the "
                         "int8 weight layout, version 3 added int4 weights)",
                         m->format_version(), kMinFormatVersion, kFormatVersion);
  const uint64_t crc_off = file_crc_offset(base, m);
  if (crc_off == 0) return Status::Error(ErrorCode::kCorruptModel, "the file_crc field is missing");

  models::ModelConfig cfg;
  Status s = detail::read_config(m->config(), &cfg);
  if (!s.ok()) return s;

  TensorCheck tc{base, m->tensors(), opts.verify_checksums, m->format_version(), 0, Status()};
  models::for_each_tensor(cfg, [&tc](const models::TensorSpec& spec) { tc.check(spec); });
  if (!tc.status.ok()) return tc.status;
  const uint32_t stored = m->tensors() ? m->tensors()->size() : 0;
  if (stored != tc.index)
    return Status::Error(ErrorCode::kCorruptModel,
                         "the file has %u tensors, config '%s' has %u (first extra: '%.64s')",
                         stored, cfg.name, tc.index, m->tensors()->Get(tc.index)->name()->c_str());

  s = check_tables(m, cfg.text_dim);
  if (!s.ok()) return s;

  if (opts.verify_checksums) {
    const uint32_t want = m->file_crc();
    const uint32_t got = file_crc32c(base, size, crc_off);
    if (want != got)
      return Status::Error(ErrorCode::kChecksumMismatch,
                           "whole-file CRC-32C mismatch (stored 0x%08x, computed 0x%08x over %zu "
                           "bytes): the file is damaged",
                           want, got, size);
  }

  MemoryPlan plan;
  s = detail::check_plan(m->plan(), cfg, &plan);
  if (!s.ok()) return s;

  out->data_ = base;
  out->size_ = size;
  out->root_ = m;
  out->config_ = cfg;
  out->plan_ = plan;
  out->checksums_verified_ = opts.verify_checksums;
  return Status::Ok();
}

int ModelView::tensor_count() const {
  return root_ && root_->tensors() ? static_cast<int>(root_->tensors()->size()) : 0;
}

TensorRef ModelView::tensor(int index) const {
  TensorRef r{};
  r.name = "";
  if (index < 0 || index >= tensor_count()) return r;
  const fb::Tensor* t = root_->tensors()->Get(static_cast<uint32_t>(index));
  r.name = t->name()->c_str();
  r.type = t->dtype() == fb::DType::I8   ? TensorType::kI8
           : t->dtype() == fb::DType::I4 ? TensorType::kI4
                                         : TensorType::kF32;
  r.rank = static_cast<int>(t->shape()->size());
  for (int i = 0; i < 4; ++i) r.shape[i] = i < r.rank ? t->shape()->Get(i) : 0;
  r.data = t->data()->data();
  r.data_bytes = t->data()->size();
  r.scales = r.quantized() ? t->scales()->data() : nullptr;
  r.row_stride = r.quantized() ? t->row_stride() : 0;
  r.max_abs_error = t->max_abs_error();
  r.rel_l2_error = t->rel_l2_error();
  return r;
}

int ModelView::find_tensor(const char* name) const {
  const int n = tensor_count();
  for (int i = 0; name && i < n; ++i)
    if (std::strcmp(root_->tensors()->Get(static_cast<uint32_t>(i))->name()->c_str(), name) == 0)
      return i;
  return -1;
}

int ModelView::task_count() const {
  return root_ && root_->tasks() ? static_cast<int>(root_->tasks()->size()) : 0;
}

TaskRef ModelView::task(int index) const {
  if (index < 0 || index >= task_count()) return TaskRef{"", "", nullptr};
  const fb::Task* t = root_->tasks()->Get(static_cast<uint32_t>(index));
  return TaskRef{t->name()->c_str(), t->instruction()->c_str(), t->embedding()->data()};
}

int ModelView::find_task(const char* name) const {
  const int n = task_count();
  for (int i = 0; name && i < n; ++i) {
    const fb::Task* t = root_->tasks()->Get(static_cast<uint32_t>(i));
    if (std::strcmp(t->name()->c_str(), name) == 0 ||
        std::strcmp(t->instruction()->c_str(), name) == 0)
      return i;
  }
  return -1;
}

int ModelView::skill_count() const {
  return root_ && root_->skills() ? static_cast<int>(root_->skills()->size()) : 0;
}

SkillRef ModelView::skill(int index) const {
  if (index < 0 || index >= skill_count()) return SkillRef{"", nullptr};
  const fb::Skill* k = root_->skills()->Get(static_cast<uint32_t>(index));
  return SkillRef{k->label()->c_str(), k->embedding()->data()};
}

// Reads root -> plan -> arena_bytes by hand: every offset is bounds-checked before use and
// every read goes through memcpy, so any byte string is safe to pass.
Status peek_arena_bytes(const void* data, size_t size, uint64_t* arena_bytes) {
  if (!data || !arena_bytes)
    return Status::Error(ErrorCode::kInvalidArgument, "peek_arena_bytes: null argument");
  const auto* b = static_cast<const uint8_t*>(data);
  auto u16 = [&](uint64_t at, uint16_t* v) {
    if (at > size || size - at < 2) return false;
    std::memcpy(v, b + at, 2);
    return true;
  };
  auto u32 = [&](uint64_t at, uint32_t* v) {
    if (at > size || size - at < 4) return false;
    std::memcpy(v, b + at, 4);
    return true;
  };
  // The position of field `vt_off` of the table at `table`, or 0 if absent or out of bounds.
  auto field = [&](uint64_t table, uint16_t vt_off) -> uint64_t {
    uint32_t soff;
    if (!u32(table, &soff)) return 0;
    const int64_t vtable = static_cast<int64_t>(table) - static_cast<int32_t>(soff);
    if (vtable < 0) return 0;
    uint16_t vt_size, fo;
    if (!u16(static_cast<uint64_t>(vtable), &vt_size) || vt_off + 2u > vt_size) return 0;
    if (!u16(static_cast<uint64_t>(vtable) + vt_off, &fo) || fo == 0) return 0;
    return table + fo;
  };
  auto bad = [&](const char* what) {
    return Status::Error(ErrorCode::kCorruptModel, "peek_arena_bytes: %s (file of %zu bytes)", what,
                         size);
  };
  if (size < 8 || !fb::ModelBufferHasIdentifier(b)) return bad("not a .smodp file");
  uint32_t root;
  if (!u32(0, &root) || root >= size) return bad("root offset out of bounds");
  const uint64_t plan_field = field(root, fb::Model::VT_PLAN);
  uint32_t plan_rel;
  if (plan_field == 0 || !u32(plan_field, &plan_rel)) return bad("no memory plan");
  const uint64_t plan = plan_field + plan_rel;
  if (plan >= size) return bad("memory plan offset out of bounds");
  const uint64_t ab = field(plan, fb::MemoryPlan::VT_ARENA_BYTES);
  if (ab == 0 || ab > size || size - ab < 8) return bad("memory plan has no arena_bytes");
  std::memcpy(arena_bytes, b + ab, 8);
  return Status::Ok();
}

}  // namespace smodp::runtime
