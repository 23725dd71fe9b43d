#pragma once
// Running a program as an MPI job from a test (header only). The test target
// defines REGIST3R_MPIEXEC (CMake's mpiexec, empty in a build without MPI).
#include <string>

#include "pipeline/distribution/mpi_session.h"
#include "tests/support/golden.h"

namespace r3::test {

// `mpiexec --oversubscribe`, allowed to run as root (CI containers need both
// variables): append `-n R program ...` (or MPMD parts separated by " : ").
inline std::string mpirun_prefix() {
  return "OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1 '" + std::string(REGIST3R_MPIEXEC) +
         "' --oversubscribe";
}

// Whether this process was started by mpirun (the child side of a two-rank test).
inline bool under_mpirun() { return std::getenv("OMPI_COMM_WORLD_SIZE") != nullptr; }

}  // namespace r3::test

// Skips (outside CI) or fails (CI=true) a test that needs mpirun when the build has no MPI.
#define R3_REQUIRE_MPIRUN()                                                                            \
  if (!::r3::MpiSession::built_with_mpi() || std::string(REGIST3R_MPIEXEC).empty()) {                  \
    if (::r3::test::in_ci()) FAIL() << "built without MPI under CI (scripts/setup.sh installs Open MPI)"; \
    GTEST_SKIP() << "built without MPI (install libopenmpi-dev openmpi-bin and reconfigure)";          \
  }
