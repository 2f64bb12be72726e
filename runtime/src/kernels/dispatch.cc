// Run-time selection of the kernel path from the CPU's features, and the dispatching entry
// points. Feature checks read data the C runtime filled in at start-up (cpuid results in
// libgcc's __cpu_model on x86-64, the auxiliary vector on aarch64) or run cpuid itself (AVX-VNNI):
// no system call.
#include <cstdlib>
#include <cstring>

#include "kernels/kernels.h"
#include "smodp/runtime/kernels.h"

#if defined(__x86_64__)
#include <cpuid.h>
#endif
#if defined(__aarch64__) && defined(__linux__)
#include <asm/hwcap.h>
#include <sys/auxv.h>
#endif

namespace smodp::runtime {

#if defined(__x86_64__)
namespace {
// AVX-VNNI is CPUID leaf 7, sub-leaf 1, EAX bit 4. Asked directly: clang's
// __builtin_cpu_supports does not know the feature. The instruction is not a system call, and
// the ymm state the OS must save is the one the avx2 check already requires.
bool cpu_has_avx_vnni() {
  unsigned a = 0, b = 0, c = 0, d = 0;
  if (!__get_cpuid_count(7, 1, &a, &b, &c, &d)) return false;
  return (a >> 4) & 1u;
}
}  // namespace
#endif

const char* to_string(KernelPath p) {
  switch (p) {
    case KernelPath::kAuto:
      return "auto";
    case KernelPath::kScalar:
      return "scalar";
    case KernelPath::kAvx2:
      return "avx2";
    case KernelPath::kAvx512Vnni:
      return "vnni";
    case KernelPath::kNeonDot:
      return "neon";
    case KernelPath::kAvxVnni:
      return "avxvnni";
  }
  return "unknown";
}

bool parse_kernel_path(const char* name, KernelPath* out) {
  if (!name || !out) return false;
  const KernelPath all[] = {KernelPath::kAuto,       KernelPath::kScalar,  KernelPath::kAvx2,
                            KernelPath::kAvx512Vnni, KernelPath::kNeonDot, KernelPath::kAvxVnni};
  for (KernelPath p : all) {
    if (std::strcmp(name, to_string(p)) == 0) {
      *out = p;
      return true;
    }
  }
  return false;
}

bool kernel_path_supported(KernelPath p) {
  switch (p) {
    case KernelPath::kAuto:
    case KernelPath::kScalar:
      return true;
    case KernelPath::kAvx2:
#if defined(__x86_64__)
      return __builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma");
#else
      return false;
#endif
    case KernelPath::kAvx512Vnni:
#if defined(__x86_64__)
      // libgcc only reports AVX-512 features when the OS saves the zmm state (XCR0).
      return __builtin_cpu_supports("avx512f") && __builtin_cpu_supports("avx512bw") &&
             __builtin_cpu_supports("avx512vnni") && __builtin_cpu_supports("avx2");
#else
      return false;
#endif
    case KernelPath::kAvxVnni:
#if defined(__x86_64__)
      return __builtin_cpu_supports("avx2") && cpu_has_avx_vnni();
#else
      return false;
#endif
    case KernelPath::kNeonDot:
#if defined(__aarch64__) && defined(__linux__)
      return (getauxval(AT_HWCAP) & HWCAP_ASIMDDP) != 0;
#else
      return false;
#endif
  }
  return false;
}

KernelPath best_kernel_path() {
  const KernelPath order[] = {KernelPath::kAvx512Vnni, KernelPath::kAvxVnni, KernelPath::kAvx2,
                              KernelPath::kNeonDot};
  for (KernelPath p : order)
    if (kernel_path_supported(p)) return p;
  return KernelPath::kScalar;
}

KernelPath resolve_kernel_path(KernelPath requested) {
  if (requested == KernelPath::kAuto) {
    const char* env = std::getenv("SMODP_KERNEL");
    KernelPath p;
    if (env && parse_kernel_path(env, &p) && p != KernelPath::kAuto && kernel_path_supported(p))
      return p;
    return best_kernel_path();
  }
  return kernel_path_supported(requested) ? requested : best_kernel_path();
}

namespace kernels {

void linear_i8(KernelPath path, const int8_t* qa, const float* sa, int rows, int qa_stride,
               const int8_t* w, const float* sw, int w_stride, int in, int out, const float* bias,
               float* y, int y_stride, bool accumulate) {
  if (rows <= 0 || out <= 0) return;
  switch (path) {
#if defined(__x86_64__)
    case KernelPath::kAvx2:
      return linear_i8_avx2(qa, sa, rows, qa_stride, w, sw, w_stride, in, out, bias, y, y_stride,
                            accumulate);
    case KernelPath::kAvx512Vnni:
      return linear_i8_avx512vnni(qa, sa, rows, qa_stride, w, sw, w_stride, in, out, bias, y,
                                  y_stride, accumulate);
    case KernelPath::kAvxVnni:
      return linear_i8_avxvnni(qa, sa, rows, qa_stride, w, sw, w_stride, in, out, bias, y, y_stride,
                               accumulate);
#endif
#if defined(__aarch64__)
    case KernelPath::kNeonDot:
      return linear_i8_neondot(qa, sa, rows, qa_stride, w, sw, w_stride, in, out, bias, y, y_stride,
                               accumulate);
#endif
    default:
      return linear_i8_scalar(qa, sa, rows, qa_stride, w, sw, w_stride, in, out, bias, y, y_stride,
                              accumulate);
  }
}

void linear_i4(KernelPath path, const int8_t* qa, const float* sa, int rows, int qa_stride,
               const uint8_t* w, const float* sw, int w_stride, int in, int out, const float* bias,
               float* y, int y_stride, bool accumulate) {
  if (rows <= 0 || out <= 0) return;
  switch (path) {
#if defined(__x86_64__)
    case KernelPath::kAvx2:
    case KernelPath::kAvxVnni:  // it implies AVX2; no 256-bit vpdpbusd int4 code (same bits)
      return linear_i4_avx2(qa, sa, rows, qa_stride, w, sw, w_stride, in, out, bias, y, y_stride,
                            accumulate);
    case KernelPath::kAvx512Vnni:
      return linear_i4_avx512vnni(qa, sa, rows, qa_stride, w, sw, w_stride, in, out, bias, y,
                                  y_stride, accumulate);
#endif
#if defined(__aarch64__)
    case KernelPath::kNeonDot:
      return linear_i4_neondot(qa, sa, rows, qa_stride, w, sw, w_stride, in, out, bias, y, y_stride,
                               accumulate);
#endif
    default:
      return linear_i4_scalar(qa, sa, rows, qa_stride, w, sw, w_stride, in, out, bias, y, y_stride,
                              accumulate);
  }
}

void linear_f32(KernelPath path, const float* x, int rows, int x_stride, const float* w, int in,
                int out, const float* bias, float* y, int y_stride, bool accumulate) {
  if (rows <= 0 || out <= 0) return;
  switch (path) {
#if defined(__x86_64__)
    case KernelPath::kAvx2:
    case KernelPath::kAvxVnni:  // VNNI has no float instructions
      return linear_f32_avx2(x, rows, x_stride, w, in, out, bias, y, y_stride, accumulate);
    case KernelPath::kAvx512Vnni:
      return linear_f32_avx512(x, rows, x_stride, w, in, out, bias, y, y_stride, accumulate);
#endif
#if defined(__aarch64__)
    case KernelPath::kNeonDot:
      return linear_f32_neon(x, rows, x_stride, w, in, out, bias, y, y_stride, accumulate);
#endif
    default:
      return linear_f32_scalar(x, rows, x_stride, w, in, out, bias, y, y_stride, accumulate);
  }
}

void linear_f32(const float* x, int rows, int x_stride, const float* w, int in, int out,
                const float* bias, float* y, int y_stride, bool accumulate) {
  if (rows <= 0 || out <= 0) return;
  linear_f32_scalar(x, rows, x_stride, w, in, out, bias, y, y_stride, accumulate);
}

}  // namespace kernels
}  // namespace smodp::runtime
