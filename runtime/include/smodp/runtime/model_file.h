// Loading a .smodp model from disk: the one way the SDK, the C API and the tools open a model
// file. The file is mapped read-only (page-aligned, so the loader's alignment rules hold) and
// verified by load_model(); failures are runtime status codes (kIo when the file cannot be
// opened or mapped), never exceptions.
#pragma once

#include <cstddef>
#include <cstdint>

#include "smodp/runtime/model.h"
#include "smodp/runtime/status.h"

namespace smodp::runtime {

// A read-only mapping of a whole file, unmapped on destruction. Move-only.
class MappedFile {
 public:
  MappedFile() = default;
  ~MappedFile();
  MappedFile(MappedFile&& other) noexcept;
  MappedFile& operator=(MappedFile&& other) noexcept;
  MappedFile(const MappedFile&) = delete;
  MappedFile& operator=(const MappedFile&) = delete;

  // kIo naming the path and the system's reason when it cannot be opened or mapped. An empty
  // file maps to a valid, aligned, zero-length span (the loader then rejects it).
  static Status open(const char* path, MappedFile* out);

  const uint8_t* data() const { return data_; }
  size_t size() const { return size_; }

 private:
  void release();
  const uint8_t* data_ = nullptr;
  size_t size_ = 0;
  void* map_ = nullptr;
};

// A mapped model file and its verified view. Move-only; the view stays valid across moves
// (it points into the mapping, which does not move).
class ModelFile {
 public:
  ModelFile() = default;
  ModelFile(ModelFile&&) noexcept = default;
  ModelFile& operator=(ModelFile&&) noexcept = default;

  // Maps `path` and verifies it with load_model(). Messages read "<path>: <code>: <why>".
  static Status open(const char* path, ModelFile* out, const LoadOptions& opts = {});

  const ModelView& view() const { return view_; }
  const MappedFile& file() const { return file_; }

 private:
  MappedFile file_;
  ModelView view_;
};

}  // namespace smodp::runtime
