// safetensors checkpoints: an 8-byte little-endian header length, a JSON header, raw
// little-endian data. Reader validates everything before handing out a view.
#pragma once

#include <cstdint>
#include <map>
#include <stdexcept>
#include <string>
#include <vector>

namespace smodp::models {

struct SafeTensorsError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

enum class DType : uint8_t { kF32, kF16, kBF16, kI8 };
const char* to_string(DType d);
size_t dtype_size(DType d);

struct SafeTensor {
  std::string name;
  DType dtype;
  std::vector<int64_t> shape;
  const uint8_t* data;  // into the owning SafeTensorsFile's buffer
  size_t nbytes;
  int64_t numel() const;
};

class SafeTensorsFile {
 public:
  // Reads and validates a whole file; the message of any error names the file.
  static SafeTensorsFile read(const std::string& path);
  // Validates `bytes` (taken by value, kept alive by the object).
  static SafeTensorsFile parse(std::vector<uint8_t> bytes, const std::string& what = "buffer");

  const std::vector<SafeTensor>& tensors() const { return tensors_; }
  const SafeTensor* find(const std::string& name) const;
  const std::map<std::string, std::string>& metadata() const { return metadata_; }
  // Converts any stored dtype to float32. Throws if the tensor is missing.
  std::vector<float> to_f32(const std::string& name) const;
  const std::vector<uint8_t>& bytes() const { return bytes_; }

 private:
  std::vector<uint8_t> bytes_;
  std::vector<SafeTensor> tensors_;
  std::map<std::string, std::string> metadata_;
};

class SafeTensorsWriter {
 public:
  void add(const std::string& name, DType dtype, const std::vector<int64_t>& shape,
           const void* data, size_t nbytes);
  void add_f32(const std::string& name, const std::vector<int64_t>& shape, const float* data);
  void set_metadata(const std::string& key, const std::string& value);
  std::vector<uint8_t> serialize() const;
  // Writes to path.tmp, flushes it to disk and renames it over path, so a reader (or a
  // killed run) never sees a half-written checkpoint.
  void write(const std::string& path) const;

 private:
  struct Entry {
    std::string name;
    DType dtype;
    std::vector<int64_t> shape;
    std::vector<uint8_t> data;
  };
  std::vector<Entry> entries_;
  std::map<std::string, std::string> metadata_;
};

// Half-precision conversions (round to nearest even).
float f16_to_f32(uint16_t h);
float bf16_to_f32(uint16_t b);
uint16_t f32_to_f16(float f);
uint16_t f32_to_bf16(float f);

std::vector<uint8_t> read_file(const std::string& path);

}  // namespace smodp::models
