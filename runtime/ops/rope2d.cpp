#include "runtime/ops/rope2d.h"

#include <algorithm>
#include <cmath>
#include <vector>

#include "runtime/ops/op_util.h"
#include "runtime/ops/rope2d_shader.h"

namespace r3::ops {

DeviceTensor make_rope2d_table(Context& ctx, int64_t positions, int64_t head_dim, float base) {
  const std::string op = "rope2d table";
  require(positions > 0 && positions <= (int64_t(1) << 20), op, "positions " + std::to_string(positions) + " out of range");
  require(head_dim > 0 && head_dim % 4 == 0 && head_dim <= 4096, op,
          "head_dim " + std::to_string(head_dim) + " must be a positive multiple of 4");
  require(std::isfinite(base) && base > 0.f, op, "base must be positive");
  const int64_t Q = head_dim / 4;
  std::vector<float> inv_freq(static_cast<size_t>(Q));
  for (int64_t i = 0; i < Q; ++i) inv_freq[size_t(i)] = 1.f / std::pow(base, float(i) / float(Q));
  std::vector<float> tab(static_cast<size_t>(positions * 2 * Q));
  for (int64_t p = 0; p < positions; ++p)
    for (int64_t i = 0; i < Q; ++i) {
      const float angle = float(p) * inv_freq[size_t(i)];
      tab[size_t(p * 2 * Q + i)] = float(std::cos(double(angle)));
      tab[size_t(p * 2 * Q + Q + i)] = float(std::sin(double(angle)));
    }
  return DeviceTensor::from_floats(ctx, {positions, 2, Q}, tab, "rope2d table");
}

void record_rope2d(CommandStream& cs, const DeviceTensor& t, const RopeParams& rp) {
  Context& ctx = cs.context();
  const std::string op = "rope2d";
  auto s = [](int64_t v) { return std::to_string(v); };
  require(rp.batch > 0 && rp.tokens_per_image > 0 && rp.grid_w > 0 && rp.num_heads > 0, op,
          "batch, tokens_per_image, grid_w and num_heads must be positive");
  require(rp.tokens_per_image % rp.grid_w == 0, op,
          "tokens_per_image " + s(rp.tokens_per_image) + " is not a multiple of grid_w " + s(rp.grid_w));
  require(rp.head_dim > 0 && rp.head_dim % 4 == 0, op, "head_dim " + s(rp.head_dim) + " must be a positive multiple of 4");
  require(rp.col_offset >= 0 && rp.col_offset + rp.num_heads * rp.head_dim <= rp.row_stride, op,
          "columns [" + s(rp.col_offset) + ", +" + s(rp.num_heads * rp.head_dim) + ") exceed row_stride " + s(rp.row_stride));
  require_float32(op, {&t});
  const int64_t rows = rp.batch * rp.tokens_per_image;
  require(t.numel() >= (rows - 1) * rp.row_stride + rp.col_offset + rp.num_heads * rp.head_dim, op,
          "tensor " + t.shape_str() + " is smaller than " + s(rows) + " rows of stride " + s(rp.row_stride));
  require_int32_indexing(op, {rows * rp.row_stride, rows * rp.num_heads * 2}, "tensor " + t.shape_str());

  const int64_t Q = rp.head_dim / 4;
  const int64_t positions = std::max(rp.grid_w, rp.tokens_per_image / rp.grid_w);

  DeviceTensor own_table;
  const DeviceTensor* table = rp.table;
  if (table) {
    require(table->shape.size() == 3 && table->shape[0] >= positions && table->shape[1] == 2 && table->shape[2] == Q &&
                table->dtype == DType::F32,
            op, "table " + table->shape_str() + " does not cover [" + s(positions) + ", 2, " + s(Q) + "]");
  } else {
    own_table = make_rope2d_table(ctx, positions, rp.head_dim, rp.base);
    table = &own_table;
  }
  const bool vec4 = Q % 4 == 0 && rp.row_stride % 4 == 0 && rp.col_offset % 4 == 0 && t.offset % 16 == 0 &&
                    table->offset % 16 == 0;
  SpecConstants sc;
  sc.set(Rope2dSpec::LocalSize, 64).set(Rope2dSpec::Vec4, vec4 ? 1 : 0);
  const Kernel& k = ctx.kernels().get("rope2d", sc);
  const Rope2dPush push{int32_t(rows),          int32_t(rp.tokens_per_image), int32_t(rp.grid_w), int32_t(rp.row_stride),
                        int32_t(rp.col_offset), int32_t(rp.num_heads),        int32_t(Q)};

  const VkFormat fmt = vec4 ? VK_FORMAT_R32G32B32A32_SFLOAT : VK_FORMAT_R32_SFLOAT;
  cs.dispatch(k, {bind(t, fmt), bind(*table, fmt), bind(t), bind(t)}, push, linear_groups(ctx, rows * rp.num_heads * 2, 64),
              "rope2d " + s(rows) + "x" + s(rp.num_heads) + "x" + s(rp.head_dim));
}

}  // namespace r3::ops
