#include "smodp/models/safetensors.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <nlohmann/json.hpp>
#include <set>

#include "smodp/models/atomic_file.h"

namespace smodp::models {
namespace {

using nlohmann::json;

// Bounds no legitimate checkpoint reaches; they keep a hostile header from exhausting memory.
constexpr uint64_t kMaxHeaderBytes = 100u << 20;
constexpr int kMaxTensorRank = 8;

[[noreturn]] void fail(const std::string& what, const std::string& why) {
  throw SafeTensorsError(what + ": " + why);
}

bool parse_dtype(const std::string& s, DType* d) {
  if (s == "F32") return *d = DType::kF32, true;
  if (s == "F16") return *d = DType::kF16, true;
  if (s == "BF16") return *d = DType::kBF16, true;
  if (s == "I8") return *d = DType::kI8, true;
  return false;
}

}  // namespace

const char* to_string(DType d) {
  switch (d) {
    case DType::kF32:
      return "F32";
    case DType::kF16:
      return "F16";
    case DType::kBF16:
      return "BF16";
    case DType::kI8:
      return "I8";
  }
  return "?";
}

size_t dtype_size(DType d) {
  switch (d) {
    case DType::kF32:
      return 4;
    case DType::kF16:
    case DType::kBF16:
      return 2;
    case DType::kI8:
      return 1;
  }
  return 0;
}

int64_t SafeTensor::numel() const {
  int64_t n = 1;
  for (auto s : shape) n *= s;
  return n;
}

std::vector<uint8_t> read_file(const std::string& path) {
  std::ifstream f(path, std::ios::binary | std::ios::ate);
  if (!f) throw SafeTensorsError(path + ": cannot open file");
  const auto size = static_cast<std::streamoff>(f.tellg());
  if (size < 0) throw SafeTensorsError(path + ": cannot read file size");
  std::vector<uint8_t> bytes(static_cast<size_t>(size));
  f.seekg(0);
  if (size > 0 && !f.read(reinterpret_cast<char*>(bytes.data()), size))
    throw SafeTensorsError(path + ": read failed");
  return bytes;
}

SafeTensorsFile SafeTensorsFile::read(const std::string& path) {
  return parse(read_file(path), path);
}

SafeTensorsFile SafeTensorsFile::parse(std::vector<uint8_t> bytes, const std::string& what) {
  SafeTensorsFile out;
  out.bytes_ = std::move(bytes);
  const auto& b = out.bytes_;
  if (b.size() < 8) fail(what, "file is shorter than the 8-byte header length (truncated?)");
  uint64_t hlen = 0;
  for (int i = 0; i < 8; ++i) hlen |= static_cast<uint64_t>(b[i]) << (8 * i);
  if (hlen > kMaxHeaderBytes)
    fail(what, "header length " + std::to_string(hlen) + " is implausible");
  if (hlen > b.size() - 8)
    fail(what, "header length " + std::to_string(hlen) + " runs past the end of the file (" +
                   std::to_string(b.size()) + " bytes; truncated?)");
  const char* hbegin = reinterpret_cast<const char*>(b.data() + 8);

  // Duplicate top-level keys would silently shadow each other in a JSON object, so the
  // parser callback sees every key as it is read.
  std::set<std::string> seen;
  std::string dup;
  int depth = 0;
  json::parser_callback_t cb = [&](int d, json::parse_event_t ev, json& parsed) {
    depth = d;
    if (ev == json::parse_event_t::key && d == 1) {
      const auto k = parsed.get<std::string>();
      if (!seen.insert(k).second && dup.empty()) dup = k;
    }
    return true;
  };
  json header;
  try {
    header = json::parse(hbegin, hbegin + hlen, cb);
  } catch (const json::exception& e) {
    fail(what, std::string("header is not valid JSON: ") + e.what());
  }
  (void)depth;
  if (!dup.empty()) fail(what, "tensor name '" + dup + "' appears twice in the header");
  if (!header.is_object()) fail(what, "header is not a JSON object");

  const uint64_t data_begin = 8 + hlen;
  const uint64_t data_size = b.size() - data_begin;
  std::vector<std::pair<uint64_t, uint64_t>> ranges;
  for (auto it = header.begin(); it != header.end(); ++it) {
    const std::string& name = it.key();
    const json& e = it.value();
    if (name == "__metadata__") {
      if (!e.is_object()) fail(what, "__metadata__ must be an object of strings");
      for (auto m = e.begin(); m != e.end(); ++m) {
        if (!m.value().is_string()) fail(what, "__metadata__['" + m.key() + "'] is not a string");
        out.metadata_[m.key()] = m.value().get<std::string>();
      }
      continue;
    }
    const std::string where = "tensor '" + name + "'";
    if (!e.is_object() || !e.contains("dtype") || !e.contains("shape") ||
        !e.contains("data_offsets"))
      fail(what, where + " needs dtype, shape and data_offsets");
    SafeTensor t;
    t.name = name;
    if (!e["dtype"].is_string() || !parse_dtype(e["dtype"].get<std::string>(), &t.dtype))
      fail(what, where + " has an unsupported dtype (F32, F16, BF16, I8 are supported)");
    const json& shp = e["shape"];
    if (!shp.is_array() || shp.size() > kMaxTensorRank) fail(what, where + " has a bad shape");
    uint64_t numel = 1;
    for (const auto& s : shp) {
      if (!s.is_number_unsigned()) fail(what, where + " has a negative or non-integer dimension");
      const uint64_t v = s.get<uint64_t>();
      if (v > (1ULL << 40) || (v && numel > (1ULL << 40) / v))
        fail(what, where + " is implausibly large");
      numel *= v;
      t.shape.push_back(static_cast<int64_t>(v));
    }
    const json& off = e["data_offsets"];
    if (!off.is_array() || off.size() != 2 || !off[0].is_number_unsigned() ||
        !off[1].is_number_unsigned())
      fail(what, where + " has malformed data_offsets");
    const uint64_t o0 = off[0].get<uint64_t>(), o1 = off[1].get<uint64_t>();
    if (o0 > o1) fail(what, where + " has data_offsets out of order");
    if (o1 > data_size)
      fail(what, where + " data ends at " + std::to_string(o1) + " but the data section has " +
                     std::to_string(data_size) + " bytes (truncated?)");
    const uint64_t expect = numel * dtype_size(t.dtype);
    if (o1 - o0 != expect)
      fail(what, where + " holds " + std::to_string(o1 - o0) +
                     " bytes but its shape and dtype need " + std::to_string(expect));
    t.data = b.data() + data_begin + o0;
    t.nbytes = static_cast<size_t>(expect);
    ranges.emplace_back(o0, o1);
    out.tensors_.push_back(std::move(t));
  }
  std::vector<size_t> order(ranges.size());
  for (size_t i = 0; i < order.size(); ++i) order[i] = i;
  std::sort(order.begin(), order.end(), [&](size_t a, size_t c) { return ranges[a] < ranges[c]; });
  for (size_t i = 1; i < order.size(); ++i) {
    const auto& prev = ranges[order[i - 1]];
    const auto& cur = ranges[order[i]];
    if (cur.first < prev.second && cur.first != cur.second && prev.first != prev.second)
      fail(what, "tensors '" + out.tensors_[order[i - 1]].name + "' and '" +
                     out.tensors_[order[i]].name + "' overlap");
  }
  return out;
}

const SafeTensor* SafeTensorsFile::find(const std::string& name) const {
  for (const auto& t : tensors_)
    if (t.name == name) return &t;
  return nullptr;
}

std::vector<float> SafeTensorsFile::to_f32(const std::string& name) const {
  const SafeTensor* t = find(name);
  if (!t) throw SafeTensorsError("tensor '" + name + "' is missing");
  const size_t n = static_cast<size_t>(t->numel());
  std::vector<float> out(n);
  for (size_t i = 0; i < n; ++i) {
    switch (t->dtype) {
      case DType::kF32:
        std::memcpy(&out[i], t->data + 4 * i, 4);
        break;
      case DType::kF16: {
        uint16_t h;
        std::memcpy(&h, t->data + 2 * i, 2);
        out[i] = f16_to_f32(h);
        break;
      }
      case DType::kBF16: {
        uint16_t h;
        std::memcpy(&h, t->data + 2 * i, 2);
        out[i] = bf16_to_f32(h);
        break;
      }
      case DType::kI8:
        out[i] = static_cast<int8_t>(t->data[i]);
        break;
    }
  }
  return out;
}

void SafeTensorsWriter::add(const std::string& name, DType dtype, const std::vector<int64_t>& shape,
                            const void* data, size_t nbytes) {
  if (name.empty() || name == "__metadata__")
    throw SafeTensorsError("invalid tensor name '" + name + "'");
  for (const auto& e : entries_)
    if (e.name == name) throw SafeTensorsError("tensor '" + name + "' added twice");
  int64_t numel = 1;
  for (auto s : shape) {
    if (s < 0) throw SafeTensorsError("tensor '" + name + "' has a negative dimension");
    numel *= s;
  }
  if (static_cast<size_t>(numel) * dtype_size(dtype) != nbytes)
    throw SafeTensorsError("tensor '" + name + "': byte count does not match shape and dtype");
  Entry e{name, dtype, shape, {}};
  e.data.assign(static_cast<const uint8_t*>(data), static_cast<const uint8_t*>(data) + nbytes);
  entries_.push_back(std::move(e));
}

void SafeTensorsWriter::add_f32(const std::string& name, const std::vector<int64_t>& shape,
                                const float* data) {
  int64_t numel = 1;
  for (auto s : shape) numel *= s;
  add(name, DType::kF32, shape, data, static_cast<size_t>(numel) * 4);
}

void SafeTensorsWriter::set_metadata(const std::string& key, const std::string& value) {
  metadata_[key] = value;
}

std::vector<uint8_t> SafeTensorsWriter::serialize() const {
  json h = json::object();
  if (!metadata_.empty()) h["__metadata__"] = metadata_;
  uint64_t off = 0;
  for (const auto& e : entries_) {
    h[e.name] = {{"dtype", to_string(e.dtype)},
                 {"shape", e.shape},
                 {"data_offsets", {off, off + e.data.size()}}};
    off += e.data.size();
  }
  std::string text = h.dump();
  // Pad with spaces so the data section starts 8-byte aligned, as other writers do.
  while ((8 + text.size()) % 8 != 0) text.push_back(' ');
  std::vector<uint8_t> out(8 + text.size() + off);
  const uint64_t n = text.size();
  for (int i = 0; i < 8; ++i) out[i] = static_cast<uint8_t>(n >> (8 * i));
  std::memcpy(out.data() + 8, text.data(), text.size());
  uint8_t* p = out.data() + 8 + text.size();
  for (const auto& e : entries_) {
    if (!e.data.empty()) std::memcpy(p, e.data.data(), e.data.size());
    p += e.data.size();
  }
  return out;
}

void SafeTensorsWriter::write(const std::string& path) const {
  const auto bytes = serialize();
  write_file_atomic(path, bytes.data(), bytes.size());
}

float f16_to_f32(uint16_t h) {
  const uint32_t sign = (h >> 15) & 1u, exp = (h >> 10) & 0x1fu, man = h & 0x3ffu;
  float v;
  if (exp == 0)
    v = std::ldexp(static_cast<float>(man), -24);
  else if (exp == 31)
    v = man ? NAN : INFINITY;
  else
    v = std::ldexp(static_cast<float>(man | 0x400u), static_cast<int>(exp) - 25);
  return sign ? -v : v;
}

float bf16_to_f32(uint16_t b) {
  const uint32_t u = static_cast<uint32_t>(b) << 16;
  float f;
  std::memcpy(&f, &u, 4);
  return f;
}

uint16_t f32_to_bf16(float f) {
  uint32_t u;
  std::memcpy(&u, &f, 4);
  if (std::isnan(f)) return 0x7fc0;
  u += 0x7fffu + ((u >> 16) & 1u);
  return static_cast<uint16_t>(u >> 16);
}

uint16_t f32_to_f16(float f) {
  uint32_t u;
  std::memcpy(&u, &f, 4);
  const uint32_t sign = (u >> 16) & 0x8000u;
  const float a = std::fabs(f);
  if (std::isnan(f)) return static_cast<uint16_t>(sign | 0x7e00u);
  if (a >= 65520.0f) return static_cast<uint16_t>(sign | 0x7c00u);
  if (a < 6.103515625e-05f) {  // subnormal half: a multiple of 2^-24
    const float q = std::nearbyint(a * 16777216.0f);
    return static_cast<uint16_t>(sign | static_cast<uint32_t>(q));
  }
  int e;
  const float m = std::frexp(a, &e);  // a = m 2^e, m in [0.5, 1)
  float mant = std::nearbyint((m * 2.0f - 1.0f) * 1024.0f);
  int exp = e - 1 + 15;
  if (mant >= 1024.0f) {
    mant = 0.0f;
    ++exp;
  }
  if (exp >= 31) return static_cast<uint16_t>(sign | 0x7c00u);
  return static_cast<uint16_t>(sign | (static_cast<uint32_t>(exp) << 10) |
                               static_cast<uint32_t>(mant));
}

}  // namespace smodp::models
