// The instruction peak of each path's int8 dot product: register-only loops of the multiply
// sequence the path's linear kernel is built on, with enough independent accumulators to
// keep every port that executes it busy (12 chains cover a 5-cycle latency at two per cycle).
// No loads, no stores: the rate is what the core can do, not what any kernel achieves, so a
// floor built on it is not lenient to a slow kernel. The operands' values do not matter (these
// instructions take the same time for any bytes), so the registers are not initialised.
#include "kernels/kernels.h"

namespace smodp::runtime::kernels {

namespace {

#if defined(__x86_64__)
#define SMODP_REPEAT12(X) X(2) X(3) X(4) X(5) X(6) X(7) X(8) X(9) X(10) X(11) X(12) X(13)

// vpdpbusd zmm: 64 byte products per instruction.
__attribute__((target("avx512f,avx512bw,avx512vnni"))) void loop_avx512vnni(long iters) {
#define SMODP_DP(n) "vpdpbusd %%zmm1, %%zmm0, %%zmm" #n "\n\t"
  __asm__ volatile("1:\n\t" SMODP_REPEAT12(SMODP_DP) "dec %0\n\t"
                                                     "jnz 1b\n\t"
                   : "+r"(iters)
                   :
                   : "xmm0", "xmm1", "xmm2", "xmm3", "xmm4", "xmm5", "xmm6", "xmm7", "xmm8",
                     "xmm9", "xmm10", "xmm11", "xmm12", "xmm13", "cc");
#undef SMODP_DP
}

// vpdpbusd ymm with the VEX encoding (AVX-VNNI): 32 byte products per instruction.
__attribute__((target("avx2,avxvnni"))) void loop_avxvnni(long iters) {
#define SMODP_DP(n) "%{vex%} vpdpbusd %%ymm1, %%ymm0, %%ymm" #n "\n\t"
  __asm__ volatile("1:\n\t" SMODP_REPEAT12(SMODP_DP) "dec %0\n\t"
                                                     "jnz 1b\n\t"
                   : "+r"(iters)
                   :
                   : "xmm0", "xmm1", "xmm2", "xmm3", "xmm4", "xmm5", "xmm6", "xmm7", "xmm8",
                     "xmm9", "xmm10", "xmm11", "xmm12", "xmm13", "cc");
#undef SMODP_DP
}

// AVX2 has no int8 dot product: vpmaddubsw (pairs to int16), vpmaddwd by ones (pairs to
// int32), vpaddd into the accumulator: 32 byte products per three instructions. Six chains,
// each with its own temporary (ymm2-7 temporaries, ymm8-13 accumulators, ymm14 the ones).
__attribute__((target("avx2"))) void loop_avx2(long iters) {
#define SMODP_MADD(t, acc)                  \
  "vpmaddubsw %%ymm1, %%ymm0, %%ymm" #t     \
  "\n\t"                                    \
  "vpmaddwd %%ymm14, %%ymm" #t ", %%ymm" #t \
  "\n\t"                                    \
  "vpaddd %%ymm" #t ", %%ymm" #acc ", %%ymm" #acc "\n\t"
  __asm__ volatile("1:\n\t" SMODP_MADD(2, 8) SMODP_MADD(3, 9) SMODP_MADD(4, 10) SMODP_MADD(5, 11)
                       SMODP_MADD(6, 12) SMODP_MADD(7, 13) "dec %0\n\t"
                                                           "jnz 1b\n\t"
                   : "+r"(iters)
                   :
                   : "xmm0", "xmm1", "xmm2", "xmm3", "xmm4", "xmm5", "xmm6", "xmm7", "xmm8",
                     "xmm9", "xmm10", "xmm11", "xmm12", "xmm13", "xmm14", "cc");
#undef SMODP_MADD
}
#undef SMODP_REPEAT12
#endif

#if defined(__aarch64__)
// sdot: 16 byte products per instruction; 12 chains (v2-v13).
__attribute__((target("arch=armv8.2-a+dotprod"))) void loop_neondot(long iters) {
#define SMODP_SDOT(n) "sdot v" #n ".4s, v0.16b, v1.16b\n\t"
  __asm__ volatile("1:\n\t" SMODP_SDOT(2) SMODP_SDOT(3) SMODP_SDOT(4) SMODP_SDOT(5) SMODP_SDOT(6)
                       SMODP_SDOT(7) SMODP_SDOT(8) SMODP_SDOT(9) SMODP_SDOT(10) SMODP_SDOT(11)
                           SMODP_SDOT(12) SMODP_SDOT(13) "subs %0, %0, #1\n\t"
                                                         "b.ne 1b\n\t"
                   : "+r"(iters)
                   :
                   : "v0", "v1", "v2", "v3", "v4", "v5", "v6", "v7", "v8", "v9", "v10", "v11",
                     "v12", "v13", "cc");
#undef SMODP_SDOT
}
#endif

}  // namespace

int i8_peak_macs_per_iteration(KernelPath path) {
  switch (path) {
#if defined(__x86_64__)
    case KernelPath::kAvx512Vnni:
      return 12 * 64;
    case KernelPath::kAvxVnni:
      return 12 * 32;
    case KernelPath::kAvx2:
      return 6 * 32;
#endif
#if defined(__aarch64__)
    case KernelPath::kNeonDot:
      return 12 * 16;
#endif
    default:
      return 0;
  }
}

void i8_peak_loop(KernelPath path, long iters) {
  if (iters <= 0) return;
  switch (path) {
#if defined(__x86_64__)
    case KernelPath::kAvx512Vnni:
      return loop_avx512vnni(iters);
    case KernelPath::kAvxVnni:
      return loop_avxvnni(iters);
    case KernelPath::kAvx2:
      return loop_avx2(iters);
#endif
#if defined(__aarch64__)
    case KernelPath::kNeonDot:
      return loop_neondot(iters);
#endif
    default:
      return;
  }
}

}  // namespace smodp::runtime::kernels
