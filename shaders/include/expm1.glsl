// Accurate exp and expm1 in float32 (a few ulp over the whole range), not
// relying on the driver's exp(), whose accuracy Vulkan leaves loose
// (3 + 2|x| ulp) and which cancels catastrophically in exp(x) - 1 near 0.
// Cody-Waite reduction x = k ln2 + r, |r| <= ln2/2, then a Taylor polynomial for
// expm1(r) and expm1(x) = 2^k expm1(r) + (2^k - 1), which adds same-signed terms
// for k > 0.
#ifndef R3_EXPM1_GLSL
#define R3_EXPM1_GLSL

// expm1(r) for |r| <= 0.35: Taylor terms to r^10 (truncation < 1e-10 relative).
float r3_expm1_reduced(float r) {
  float q = 1.0 / 3628800.0;
  q = q * r + 1.0 / 362880.0;
  q = q * r + 1.0 / 40320.0;
  q = q * r + 1.0 / 5040.0;
  q = q * r + 1.0 / 720.0;
  q = q * r + 1.0 / 120.0;
  q = q * r + 1.0 / 24.0;
  q = q * r + 1.0 / 6.0;
  q = q * r + 0.5;
  return r + (r * r) * q;
}

// Splits x = k ln2 + r; the high part of ln2 has 16 significant bits so k*hi is exact.
float r3_exp_reduce(float x, out int k) {
  float kf = floor(x * 1.44269504088896341 + 0.5);
  k = int(kf);
  precise float r = x - kf * 0.693145751953125;
  r = r - kf * 1.42860682030941723212e-6;
  return r;
}

float r3_expm1(float x) {
  if (isnan(x)) return x;
  if (x > 88.72284) return uintBitsToFloat(0x7f800000u);
  if (x < -17.0) return -1.0;  // exp(x) < ulp(1)/2
  if (abs(x) <= 0.34657359) return r3_expm1_reduced(x);
  int k;
  float r = r3_exp_reduce(x, k);
  float e = r3_expm1_reduced(r);
  if (k > 100) return ldexp(e + 1.0, k);  // the -1 is far below one ulp
  float s = ldexp(1.0, k);
  return s * e + (s - 1.0);
}

float r3_exp(float x) {
  if (isnan(x)) return x;
  if (x > 88.72284) return uintBitsToFloat(0x7f800000u);
  if (x < -103.97) return 0.0;
  int k;
  float r = r3_exp_reduce(x, k);
  float e = r3_expm1_reduced(r) + 1.0;
  // Two steps keep 2^k representable when the result is subnormal or near the top.
  int k1 = k / 2;
  return ldexp(ldexp(e, k1), k - k1);
}

#endif
