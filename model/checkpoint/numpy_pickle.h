#pragma once
// Plain pickles of numpy arrays (what `pickle.dump` writes for a dict holding
// ndarrays, e.g. asmk's Codebook.state_dict()), read through the restricted
// unpickler with the NumpyArrays vocabulary: nothing is imported or called;
// numpy's reduce protocol (_reconstruct + BUILD with
// (version, shape, dtype, is_fortran, raw bytes)) is interpreted here as data.
#include <string>

#include "core/host_tensor.h"
#include "model/checkpoint/pickle.h"

namespace r3 {

// Unpickles the file at `path` (the whole file is the pickle). Throws r3::Error
// naming the file on a refused global, truncation or a malformed opcode.
pickle::Unpickled read_numpy_pickle(const std::string& path);

// The array object `r` as a contiguous C-order tensor (Fortran-order data are
// transposed). `where` names it in messages ("codebook.pkl: state.centroids").
// Accepted dtypes: float16/32/64, int8..int64, uint8, bool, little-endian or
// byte-order-free; big-endian, structured and object arrays are refused, as is
// data whose size disagrees with the shape.
HostTensor ndarray_tensor(const pickle::Unpickled& u, pickle::Ref r, const std::string& where);

}  // namespace r3
