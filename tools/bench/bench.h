#pragma once
#include <string>
#include <vector>

namespace r3::bench {
// `regist3r bench kernels ...` (arguments after "kernels").
int run_kernel_bench(const std::vector<std::string>& argv);
// `regist3r bench model ...`.
int run_model_bench(const std::vector<std::string>& argv);
// `regist3r bench scale ...`: reconstruct on growing collections, time and peak RSS.
int run_scale_bench(const std::vector<std::string>& argv);
// `regist3r bench eval ...`: point-cloud metrics at scale, k-d trees compared.
int run_eval_bench(const std::vector<std::string>& argv);
// `regist3r bench retrieval ...`: ASMK at the official scale on random features.
int run_retrieval_bench(const std::vector<std::string>& argv);
// `regist3r bench export ...`: write_reconstruction on a large synthetic reconstruction, seconds and peak RSS.
int run_export_bench(const std::vector<std::string>& argv);
}  // namespace r3::bench
