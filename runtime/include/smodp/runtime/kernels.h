// Choice of compute kernels. One binary carries every path its architecture can run; the
// path is picked at run time from the CPU's features (or forced by the caller or by the
// environment variable SMODP_KERNEL). Every path gives bit-identical results, so the choice
// only changes speed.
#pragma once

#include <cstdint>

namespace smodp::runtime {

enum class KernelPath : uint8_t {
  kAuto,        // resolve at run time (see resolve_kernel_path)
  kScalar,      // portable C++, the reference every other path must match bit for bit
  kAvx2,        // x86-64 AVX2 (int8 via the sign trick, maddubs + madd)
  kAvx512Vnni,  // x86-64 AVX-512 F/BW/VNNI (vpdpbusd)
  kNeonDot,     // aarch64 Advanced SIMD with the dot-product extension (sdot)
  kAvxVnni,     // x86-64 AVX2 with AVX-VNNI (vpdpbusd on 256-bit registers, no AVX-512)
};

// "auto", "scalar", "avx2", "vnni", "neon", "avxvnni".
const char* to_string(KernelPath p);

// Accepts the names to_string gives (case-sensitive); false and *out untouched otherwise.
bool parse_kernel_path(const char* name, KernelPath* out);

// True if this build carries the path and this CPU (and OS) can run it. kAuto and kScalar are
// always supported.
bool kernel_path_supported(KernelPath p);

// The fastest supported path on this CPU: kAvx512Vnni > kAvxVnni > kAvx2 > kScalar on x86-64,
// kNeonDot > kScalar on aarch64.
KernelPath best_kernel_path();

// kAuto -> the path named by SMODP_KERNEL if it is set, valid and supported, otherwise
// best_kernel_path(). An explicit request is returned as is if supported, otherwise
// best_kernel_path(), so the result is always safe to run. Reads the environment: call it
// at setup (Policy::create), not on the hot path.
KernelPath resolve_kernel_path(KernelPath requested);

}  // namespace smodp::runtime
