#pragma once
// Linear layer as GEMM: y = x W^T (+ b), optional exact GELU, optional residual
// add, with W in PyTorch Linear layout [out, in] or pre-packed for the tiled
// kernel (the fast path: pack once, at weight upload).
#include <cstdint>
#include <optional>
#include <span>

#include <string>
#include <vector>

#include "runtime/command_stream.h"
#include "runtime/context.h"
#include "runtime/ops/linear_weight_layout.h"

namespace r3::ops {

enum class Activation { None, Gelu };

// GEMM kernel variants (issue #6). Auto picks by device: CpuTiled on CPU
// devices (lavapipe), SharedMemory on GPUs. Tests and the bench force one.
// - CpuTiled: gemm_tiled.comp, large register tiles, texel loads, no shared
//   memory (the fast path on lavapipe; runs on any device).
// - SharedMemory: gemm_smem.comp, BM x BN workgroup tiles with X and W staged
//   in shared memory, TM x TN register sub-tiles (tile sizes: SmemTile).
// - CoopMatrix: VK_KHR_cooperative_matrix. Not built: the toolchain's glslc
//   (glslang 12) cannot compile GL_KHR_cooperative_matrix; gemm_variant_unavailable
//   says so, and record_linear refuses it.
enum class GemmVariant { Auto, CpuTiled, SharedMemory, CoopMatrix };
const char* gemm_variant_name(GemmVariant v);  // "auto", "cpu-tiled", "smem", "coopmat"
// Parses a name above; throws r3::Error naming the accepted names.
GemmVariant parse_gemm_variant(const std::string& name);
// Why `v` cannot run on the device ("" if it can), e.g. "device lacks VK_KHR_cooperative_matrix".
std::string gemm_variant_unavailable(const DeviceInfo& info, GemmVariant v);

// Shared-memory variant tiles; 0 picks by shape and device limits. BK counts
// K values (multiple of 4); (BM/TM)*(BN/TN) invocations per workgroup; shared
// memory (BK*(BM+1) + BK*BN) * 4 bytes must fit maxComputeSharedMemorySize.
struct SmemTile {
  int bm = 0, bn = 0, bk = 0, tm = 0, tn = 0;
};

// Tensors are held by value (a DeviceTensor is a view that keeps its buffer
// alive), so options never point into a container that may move.
struct LinearOptions {
  std::optional<DeviceTensor> bias;      // [N]
  Activation activation = Activation::None;
  std::optional<DeviceTensor> residual;  // [M, N], added after the activation
  // Register tile per invocation (rows x columns); 0 picks by device (CPU
  // devices: 16 columns and 4..28 rows chosen to tile M with little padding,
  // e.g. 28 for 196 tokens, 24 for 768; other devices 8 x 8). Rows: 1..32,
  // columns: 4, 8 or 16.
  int tile_m = 0, tile_n = 0;
  // Tiled kernel column order (see gemm_tiled.comp): -1 by shape; 0 adjacent,
  // 1 interleaved across a subgroup, 2 interleaved in groups of 4 columns.
  int interleave = -1;
  // Tiled kernel: the GELU epilogue unrolled (1) or looped (0); -1 by driver
  // (looped on Mesa 22's lavapipe, unrolled elsewhere).
  int unroll_activation = -1;
  // Kernel variant. tile_m / tile_n / interleave are CpuTiled options: with
  // any of them set, Auto means CpuTiled.
  GemmVariant variant = GemmVariant::Auto;
  SmemTile smem;  // SharedMemory tiles
};

// The concrete variant `opt` runs on `info` (never Auto).
GemmVariant resolve_gemm_variant(const DeviceInfo& info, const LinearOptions& opt);
// The SharedMemory tiles chosen for M rows (opt.smem with zeros filled in);
// throws r3::Error when a tile breaks the rules above or the device limits.
SmemTile resolve_smem_tile(const DeviceInfo& info, int64_t M, const SmemTile& requested);

// A weight in the packed layout (linear_weight_layout.h) on the device: `packed` holds

// linear_packed_size(n, k) values, float32 or float16, shape {K4, NP, 4}.
struct PackedLinearWeight {
  DeviceTensor packed;
  int64_t n = 0, k = 0;
};

// Uploads a host weight w [N, K] (PyTorch layout) packed, stored as `storage`
// (F32, or F16 rounded to nearest even).
PackedLinearWeight upload_packed_linear_weight(Context& ctx, std::span<const float> w, int64_t N, int64_t K,
                                               const std::string& label = "linear weight (packed)",
                                               DType storage = DType::F32);

// Records the packing of a device weight w [N, K] (float32 or float16) into a
// new float32 tensor (same layout as pack_linear_weight). For tests and small
// weights; the model packs on the host to avoid a second device copy.
PackedLinearWeight record_pack_linear_weight(CommandStream& cs, const DeviceTensor& w,
                                             const std::string& label = "linear weight (packed)");

// Kernel tuning (runtime/tuning.h). With nothing forced in the options
// (variant Auto, no tiles), record_linear takes its configuration from the
// context's tuning table for the call's shape class, or its built-in default.
// Knobs: variant (0 tiled, 1 shared memory); tiled: tm, tn, il (interleave);
// shared memory: bm, bn, bk, tm, tn.
std::string linear_shape_class(int64_t M, int64_t N, int64_t K, DType weight, bool packed, const LinearOptions& opt);
// The configurations tried for M rows and N columns on `info`, the built-in default first.
std::vector<KernelConfig> linear_candidates(const DeviceInfo& info, int64_t M, int64_t N);
// `opt` with the configuration's knobs forced.
LinearOptions with_linear_config(LinearOptions opt, const KernelConfig& config);

// x: [..., K] (M = numel / K rows), w: [N, K], y: [..., N] with M rows. Any
// shape. CpuTiled: K % 4 == 0 with 16-byte aligned x / w uses the tiled kernel,
// else the small-tile fallback; SharedMemory: any shape. FLOPs: 2 * M * N * K.
void record_linear(CommandStream& cs, const DeviceTensor& x, const DeviceTensor& w,
                   const DeviceTensor& y, const LinearOptions& opt = {});

// The same with a packed weight (fastest; any M, N, K).
void record_linear(CommandStream& cs, const DeviceTensor& x, const PackedLinearWeight& w,
                   const DeviceTensor& y, const LinearOptions& opt = {});

}  // namespace r3::ops
