#include "model/architecture/flops.h"

namespace r3 {
namespace {

double block_flops(double N, double C, double hidden, bool cross, double Nk) {
  double f = 2 * N * C * 3 * C + 2 * 2 * N * N * C + 2 * N * C * C + 2 * 2 * N * C * hidden;
  if (cross) f += 2 * N * C * C + 2 * 2 * Nk * C * C + 2 * 2 * N * Nk * C + 2 * N * C * C;
  return f;
}

double conv(double cout, double cin, double k, double ho, double wo) { return 2 * cout * cin * k * k * ho * wo; }

}  // namespace

StageFlops stage_flops(const ModelDescription& c, int64_t H, int64_t W) {
  StageFlops s;
  const double P = c.patch_size, h = double(H / c.patch_size), w = double(W / c.patch_size), N = h * w;
  const double Ce = c.enc_embed_dim, Cd = c.dec_embed_dim;
  auto encoder = [&](double cin) { return 2 * N * Ce * cin * P * P + c.enc_depth * block_flops(N, Ce, c.enc_mlp_dim, false, 0); };
  s.target_encoder = encoder(3);
  if (c.kind == ModelDescription::Kind::Regist3R) {
    s.reference_encoder = encoder(c.ref_in_channels);
    s.reference_decoder = 2 * N * Ce * Cd + (c.dec_depth - 1) * block_flops(N, Cd, c.dec_mlp_dim, false, 0);
  }
  s.target_decoder = 2 * N * Ce * Cd + c.dec_depth * block_flops(N, Cd, c.dec_mlp_dim, true, N);
  if (c.head_type == ModelDescription::HeadType::Linear) {
    s.head = 2 * N * Cd * 4 * P * P;
  } else {
    const auto& L = c.dpt_layer_dims;
    const double F = c.dpt_feature_dim, tok[4] = {Ce, Cd, Cd, Cd};
    const double hk[4] = {4 * h, 2 * h, h, double((H / c.patch_size - 1) / 2 + 1)};
    const double wk[4] = {4 * w, 2 * w, w, double((W / c.patch_size - 1) / 2 + 1)};
    double f = 0;
    for (int k = 0; k < 4; ++k) f += conv(L[k], tok[k], 1, h, w);         // 1x1 projections
    f += 2 * L[0] * L[0] * 16 * h * w + 2 * L[1] * L[1] * 4 * h * w;       // transposed convs
    f += conv(L[3], L[3], 3, hk[3], wk[3]);                                 // stride-2 conv
    for (int k = 0; k < 4; ++k) f += conv(F, L[k], 3, hk[k], wk[k]);       // layer_rn
    // Fusion blocks at levels h/2 (4), h (3), 2h (2), 4h (1): RCUs and out_conv after x2 upsampling.
    const double lh[4] = {hk[3], h, 2 * h, 4 * h}, lw[4] = {wk[3], w, 2 * w, 4 * w};
    for (int k = 0; k < 4; ++k) {
      int rcus = k == 0 ? 1 : 2;
      f += rcus * 2 * conv(F, F, 3, lh[k], lw[k]) + conv(F, F, 1, 2 * lh[k], 2 * lw[k]);
    }
    f += conv(c.dpt_head_mid_dim, F, 3, 8 * h, 8 * w) + conv(c.dpt_last_dim, c.dpt_head_mid_dim, 3, 16 * h, 16 * w) +
         conv(4, c.dpt_last_dim, 1, 16 * h, 16 * w);
    s.head = f;
  }
  return s;
}

}  // namespace r3
