// A read-only memory mapping of a whole file: how tools and the runtime read .smodp files
// in place (page-aligned, so the loader's alignment rules hold).
#pragma once

#include <cstddef>
#include <cstdint>
#include <string>

namespace smodp::converter {

class MappedFile {
 public:
  // Throws ConvertError naming the file when it cannot be opened or mapped.
  explicit MappedFile(const std::string& path);
  ~MappedFile();
  MappedFile(const MappedFile&) = delete;
  MappedFile& operator=(const MappedFile&) = delete;

  const uint8_t* data() const { return data_; }
  size_t size() const { return size_; }

 private:
  const uint8_t* data_ = nullptr;
  size_t size_ = 0;
  void* map_ = nullptr;
};

}  // namespace smodp::converter
