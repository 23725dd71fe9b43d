#pragma once
// The dot products of ASMK's nearest-centroid search: out[i*m + j] = <x_i, c_j>
// for rows x [n, dim] and c [m, dim] (both row-major), float32 with float32
// accumulation. An AVX2+FMA kernel where the CPU has them (chosen at run
// time; the build targets plain x86-64), else Eigen's GEMM.
namespace r3 {

void dot_products(const float* x, int n, const float* c, int m, int dim, float* out);

// Whether dot_products uses the AVX2+FMA kernel on this CPU.
bool dot_products_vectorised();

}  // namespace r3
