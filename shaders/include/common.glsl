// Shared helpers for compute shaders.
#ifndef R3_COMMON_GLSL
#define R3_COMMON_GLSL

// erfc(a) for a >= 0.5: W. J. Cody's rational approximations (Math. Comp. 1969),
// computed directly rather than as 1 - erf so GELU keeps its relative accuracy
// for negative inputs.
float r3_erfc_pos(float a) {
  if (a < 4.0) {
    float num = (((((((2.15311535474403846e-8 * a + 0.564188496988670089) * a + 8.88314979438837594) * a +
                     66.1191906371416295) * a + 298.635138197400131) * a + 881.952221241769090) * a +
                  1712.04761263407058) * a + 2051.07837782607147) * a + 1230.33935479799725;
    float den = (((((((a + 15.7449261107098347) * a + 117.693950891312499) * a + 537.181101862009858) * a +
                    1621.38957456669019) * a + 3290.79923573345963) * a + 4362.61909014324716) * a +
                 3439.36767414372164) * a + 1230.33935480374942;
    return exp(-a * a) * num / den;
  }
  if (a > 10.0) return 0.0;
  float z = 1.0 / (a * a);
  float num = ((((0.0163153871373020978 * z + 0.305326634961232344) * z + 0.360344899949804439) * z +
                0.125781726111229246) * z + 0.0160837851487422766) * z + 6.58749161529837803e-4;
  float den = ((((z + 2.56852019228982242) * z + 1.87295284992346725) * z + 0.527905102951428412) * z +
               0.0605183413124413191) * z + 2.33520497626869185e-3;
  return exp(-a * a) / a * (0.564189583547756287 - z * num / den);
}

// 1 + erf(x), accurate for all x.
float r3_one_plus_erf(float x) {
  float a = abs(x);
  if (a < 0.5) {
    float t = x * x;
    float num = (((0.185777706184603153 * t + 3.16112374387056560) * t + 113.864154151050156) * t +
                 377.485237685302021) * t + 3209.37758913846947;
    float den = (((t + 23.6012909523441209) * t + 244.024637934444173) * t + 1282.61652607737228) * t +
                2844.23683343917062;
    return 1.0 + x * num / den;
  }
  float c = r3_erfc_pos(a);
  return x > 0.0 ? 2.0 - c : c;
}

// Exact-erf GELU as torch.nn.GELU(): 0.5 x (1 + erf(x / sqrt 2)).
// Slot of column n in the packed Linear weight layout (linear_weight_layout.h):
// within each block of 32 columns, column 4l + c sits in slot 8c + l.
int r3_linear_pack_slot(int n) { return (n & ~31) | ((n & 3) << 3) | ((n >> 2) & 7); }

float r3_gelu(float x) { return 0.5 * x * r3_one_plus_erf(x * 0.70710678118654752); }

#endif
