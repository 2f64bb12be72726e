// libFuzzer target: the trainer's HDF5 demonstration reader on generated files. The input
// does not become the file's bytes (that would fuzz the HDF5 library, not this reader); it
// chooses what a well-formed HDF5 file holds: which groups, datasets and attributes exist,
// their names, types, shapes and values (NaN, huge declared sizes, ragged lengths, bad
// JSON). read_demo_file must then return demos that are consistent, or throw DataError;
// any other exception, crash or out-of-bounds access is a bug.
#include <hdf5.h>
#include <unistd.h>

#include <cstddef>
#include <cstdint>
#include <cstring>
#include <string>
#include <vector>

#include "smodp/models/config_json.h"
#include "smodp/trainer/data.h"

namespace {

struct Bytes {
  const uint8_t* p;
  size_t n;
  uint8_t u8() {
    if (!n) return 0;
    --n;
    return *p++;
  }
  float f32() {
    uint32_t v = 0;
    for (int i = 0; i < 4; ++i) v = v << 8 | u8();
    float f;
    std::memcpy(&f, &v, 4);
    return (v >> 28) == 0xF ? f : static_cast<float>(v % 2001) * 0.001f - 1.0f;  // mostly tame
  }
};

void string_attr(hid_t obj, const char* name, const std::string& value) {
  const hid_t type = H5Tcopy(H5T_C_S1);
  H5Tset_size(type, value.size() + 1);
  const hid_t space = H5Screate(H5S_SCALAR);
  const hid_t attr = H5Acreate2(obj, name, type, space, H5P_DEFAULT, H5P_DEFAULT);
  H5Awrite(attr, type, value.c_str());
  H5Aclose(attr);
  H5Sclose(space);
  H5Tclose(type);
}

void number_attr(hid_t obj, const char* name, double v) {
  const hid_t space = H5Screate(H5S_SCALAR);
  const hid_t attr = H5Acreate2(obj, name, H5T_NATIVE_DOUBLE, space, H5P_DEFAULT, H5P_DEFAULT);
  H5Awrite(attr, H5T_NATIVE_DOUBLE, &v);
  H5Aclose(attr);
  H5Sclose(space);
}

// A dataset of `dims`; with `huge` its first dimension is declared enormous but nothing is
// written (chunked storage costs nothing until written), as a corrupt or hostile file may.
void dataset(hid_t loc, const char* name, std::vector<hsize_t> dims, bool as_uint8, bool huge,
             Bytes& b) {
  if (huge) dims[0] = hsize_t(1) << (20 + b.u8() % 24);
  const hid_t space = H5Screate_simple(static_cast<int>(dims.size()), dims.data(), nullptr);
  const hid_t plist = H5Pcreate(H5P_DATASET_CREATE);
  std::vector<hsize_t> chunk(dims.size(), 1);
  H5Pset_chunk(plist, static_cast<int>(chunk.size()), chunk.data());
  const hid_t type = as_uint8 ? H5T_NATIVE_UINT8 : H5T_NATIVE_FLOAT;
  const hid_t ds = H5Dcreate2(loc, name, type, space, H5P_DEFAULT, plist, H5P_DEFAULT);
  if (!huge) {
    size_t n = 1;
    for (hsize_t d : dims) n *= d;
    if (as_uint8) {
      std::vector<uint8_t> v(n);
      for (auto& x : v) x = b.u8();
      H5Dwrite(ds, type, H5S_ALL, H5S_ALL, H5P_DEFAULT, v.data());
    } else {
      std::vector<float> v(n);
      for (auto& x : v) x = b.f32();
      H5Dwrite(ds, type, H5S_ALL, H5S_ALL, H5P_DEFAULT, v.data());
    }
  }
  H5Dclose(ds);
  H5Pclose(plist);
  H5Sclose(space);
}

std::string demo_name(Bytes& b) {
  const uint8_t k = b.u8();
  if (k % 8 == 0) return "demo_" + std::string(1 + b.u8() % 14, static_cast<char>('1' + k % 9));
  if (k % 8 == 1) return k & 16 ? "demo_" : "demo_x" + std::to_string(k);
  return "demo_" + std::to_string(k % 5);
}

void write_demo(hid_t data, Bytes& b) {
  const std::string name = demo_name(b);
  const hid_t demo = H5Gcreate2(data, name.c_str(), H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT);
  if (demo < 0) return;  // a repeated name
  const uint8_t flags = b.u8();
  const hsize_t t = b.u8() % 6;
  if (flags & 1) number_attr(demo, "control_freq", static_cast<double>(b.f32()) * 40);
  if (flags & 2)
    dataset(demo, "actions", {t + (b.u8() % 8 == 0), 1 + b.u8() % 8u}, false,
            (flags & 0xC0) == 0xC0, b);
  if (flags & 4) dataset(demo, "dones", {t}, false, false, b);
  const hid_t obs = H5Gcreate2(demo, "obs", H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT);
  if (flags & 8) dataset(obs, "joint_states", {t, 1 + b.u8() % 8u}, false, false, b);
  if (flags & 16) dataset(obs, "gripper_states", {t + (b.u8() % 8 == 0)}, false, false, b);
  for (const char* cam : {"agentview_rgb", "eye_in_hand_rgb"}) {
    const uint8_t c = b.u8();
    if (c % 8 == 0) continue;
    const hsize_t s = 1 + c / 8 % 8;
    std::vector<hsize_t> dims = {t, s, s, 3};
    if (c % 8 == 1) dims = {t, s, s + 1, 3};
    if (c % 8 == 2) dims = {t, s, s};
    dataset(obs, cam, dims, c % 8 != 3, (flags & 0xC0) == 0x80, b);
  }
  H5Gclose(obs);
  H5Gclose(demo);
}

// One episode in ALOHA's layout at the file's root, parts of it missing or malformed.
void write_aloha(hid_t f, Bytes& b) {
  const uint8_t flags = b.u8();
  const hsize_t t = b.u8() % 6;
  if (flags & 1) string_attr(f, "language_instruction", "hand over the red cube");
  if (flags & 2) number_attr(f, "control_freq", static_cast<double>(b.f32()) * 100);
  if (flags & 4)
    dataset(f, "action", {t + (b.u8() % 8 == 0), 1 + b.u8() % 16u}, false, (flags & 0xC0) == 0xC0,
            b);
  const hid_t obs = H5Gcreate2(f, "observations", H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT);
  if (flags & 8) dataset(obs, "qpos", {t + (b.u8() % 8 == 0), 1 + b.u8() % 16u}, false, false, b);
  if (flags & 16) dataset(obs, "qvel", {t, 14}, false, false, b);
  const hid_t images = H5Gcreate2(obs, "images", H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT);
  for (const char* cam : {"cam_high", "cam_low", "cam_left_wrist", "cam_right_wrist"}) {
    const uint8_t c = b.u8();
    if (c % 8 == 0) continue;
    const hsize_t s = 1 + c / 8 % 8;
    std::vector<hsize_t> dims = {t, s, s, 3};
    if (c % 8 == 1) dims = {t + 1, s, s, 3};
    if (c % 8 == 2) dims = {t, s, s};
    dataset(images, cam, dims, c % 8 != 3, (flags & 0xC0) == 0x80, b);
  }
  H5Gclose(images);
  H5Gclose(obs);
}

// Returns whether the file holds ALOHA's layout (then the `aloha` config fits it).
bool write_file(const std::string& path, Bytes& b) {
  const hid_t f = H5Fcreate(path.c_str(), H5F_ACC_TRUNC, H5P_DEFAULT, H5P_DEFAULT);
  const uint8_t flags = b.u8();
  const bool aloha = flags % 16 == 0 && (flags & 16);
  if (aloha) write_aloha(f, b);
  if (flags % 16 != 0) {
    const hid_t data = H5Gcreate2(f, "data", H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT);
    static const char* kInfo[] = {R"({"language_instruction": "open the drawer"})",
                                  R"({"language_instruction": 7})", R"({"language_instr)", "[]"};
    if (flags & 16) string_attr(data, "problem_info", kInfo[b.u8() % 4]);
    if (flags & 32) string_attr(data, "language_instruction", "put the bowl on the plate");
    if (flags & 64)
      string_attr(
          data, "env_args",
          b.u8() & 1 ? R"({"env_kwargs": {"control_freq": 0}})" : R"({"env_kwargs": [1, 2]})");
    const int demos = b.u8() % 4;
    for (int i = 0; i < demos; ++i) write_demo(data, b);
    H5Gclose(data);
  }
  H5Fclose(f);
  return aloha;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  static const std::string path =
      (getenv("TMPDIR") ? std::string(getenv("TMPDIR")) : std::string("/tmp")) +
      "/smodp_fuzz_hdf5_" + std::to_string(getpid()) + ".hdf5";
  static const smodp::models::ModelConfig tiny = smodp::models::load_config("tiny");
  static const smodp::models::ModelConfig aloha = smodp::models::load_config("aloha");
  H5Eset_auto2(H5E_DEFAULT, nullptr, nullptr);
  Bytes b{data, size};
  const bool with_config = b.u8() & 1;
  const bool is_aloha = write_file(path, b);
  using namespace smodp::trainer;
  try {
    const smodp::models::ModelConfig* cfg = is_aloha ? &aloha : &tiny;
    const auto demos = read_demo_file(path, DataOptions{}, with_config ? cfg : nullptr);
    for (const Demo& d : demos) {
      if (d.length < 1 || d.actions.size() != static_cast<size_t>(d.length) * d.action_dim ||
          d.proprio.size() != static_cast<size_t>(d.length) * d.proprio_dim)
        __builtin_trap();
      for (int v = 0; v < d.n_views(); ++v)
        if (d.views[v].size() != static_cast<size_t>(d.length) * d.image_size * d.image_size * 3)
          __builtin_trap();
    }
  } catch (const DataError&) {
  }
  return 0;
}
