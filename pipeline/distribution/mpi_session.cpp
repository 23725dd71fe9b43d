#include "pipeline/distribution/mpi_session.h"

#include <algorithm>
#include <chrono>
#include <thread>
#include <cstdio>
#include <cstdlib>

#include "core/error.h"

#ifdef REGIST3R_HAVE_MPI
#include <mpi.h>
#endif

namespace r3 {
namespace {

// Started by mpirun (Open MPI, or any PMIx / PMI launcher)?
bool launched_by_mpirun() {
  for (const char* v : {"OMPI_COMM_WORLD_SIZE", "PMIX_RANK", "PMI_RANK"})
    if (std::getenv(v)) return true;
  return false;
}

constexpr size_t kPiece = size_t(1) << 30;

#ifdef REGIST3R_HAVE_MPI
// Waits for a message without spinning: Open MPI's blocking receive polls at
// full speed, which on a machine shared with the device threads (lavapipe
// runs on the CPU) halves the speed of the rank that is working.
MPI_Status wait_for(int from, int tag) {
  MPI_Status st;
  for (int flag = 0;;) {
    if (MPI_Iprobe(from, tag, MPI_COMM_WORLD, &flag, &st) != MPI_SUCCESS) throw Error("MPI: probe failed");
    if (flag) return st;
    std::this_thread::sleep_for(std::chrono::milliseconds(2));
  }
}
#endif

}  // namespace

bool MpiSession::built_with_mpi() {
#ifdef REGIST3R_HAVE_MPI
  return true;
#else
  return false;
#endif
}

MpiSession& MpiSession::get() {
  static MpiSession session;
  return session;
}

MpiSession::MpiSession() {
#ifdef REGIST3R_HAVE_MPI
  if (!launched_by_mpirun()) return;
  int done = 0;
  MPI_Initialized(&done);
  // Only the main thread calls MPI; device threads run beside it.
  int provided = 0;
  if (!done && MPI_Init_thread(nullptr, nullptr, MPI_THREAD_FUNNELED, &provided) != MPI_SUCCESS)
    throw Error("MPI: cannot initialise (started by mpirun?)");
  initialised_ = true;
  // Errors come back as codes (turned into r3::Error naming the peer), not as
  // an abort deep inside a call.
  MPI_Comm_set_errhandler(MPI_COMM_WORLD, MPI_ERRORS_RETURN);
  MPI_Comm_rank(MPI_COMM_WORLD, &rank_);
  MPI_Comm_size(MPI_COMM_WORLD, &size_);
#endif
}

MpiSession::~MpiSession() {
#ifdef REGIST3R_HAVE_MPI
  int finalized = 0;
  MPI_Finalized(&finalized);
  if (initialised_ && !finalized) MPI_Finalize();
#endif
}

void MpiSession::send(int to, int tag, const std::vector<uint8_t>& bytes) {
#ifdef REGIST3R_HAVE_MPI
  if (!initialised_) throw Error("MPI: not in an MPI job, cannot send to rank " + std::to_string(to));
  const uint64_t n = bytes.size();
  if (MPI_Send(&n, 1, MPI_UINT64_T, to, tag, MPI_COMM_WORLD) != MPI_SUCCESS)
    throw Error("MPI: sending to rank " + std::to_string(to) + " failed");
  for (size_t at = 0; at < bytes.size(); at += kPiece) {
    const int count = int(std::min(kPiece, bytes.size() - at));
    if (MPI_Send(bytes.data() + at, count, MPI_BYTE, to, tag, MPI_COMM_WORLD) != MPI_SUCCESS)
      throw Error("MPI: sending to rank " + std::to_string(to) + " failed");
  }
#else
  (void)bytes;
  (void)tag;
  throw Error("MPI: this build has no MPI, cannot send to rank " + std::to_string(to));
#endif
}

std::vector<uint8_t> MpiSession::receive(int from, int tag) {
#ifdef REGIST3R_HAVE_MPI
  if (!initialised_) throw Error("MPI: not in an MPI job, cannot receive from rank " + std::to_string(from));
  wait_for(from, tag);
  uint64_t n = 0;
  if (MPI_Recv(&n, 1, MPI_UINT64_T, from, tag, MPI_COMM_WORLD, MPI_STATUS_IGNORE) != MPI_SUCCESS)
    throw Error("MPI: receiving from rank " + std::to_string(from) + " failed");
  std::vector<uint8_t> bytes(n);
  for (size_t at = 0; at < bytes.size(); at += kPiece) {
    const int count = int(std::min(kPiece, bytes.size() - at));
    if (MPI_Recv(bytes.data() + at, count, MPI_BYTE, from, tag, MPI_COMM_WORLD, MPI_STATUS_IGNORE) != MPI_SUCCESS)
      throw Error("MPI: receiving from rank " + std::to_string(from) + " failed");
  }
  return bytes;
#else
  (void)tag;
  throw Error("MPI: this build has no MPI, cannot receive from rank " + std::to_string(from));
#endif
}

int MpiSession::probe_any(int tag) {
#ifdef REGIST3R_HAVE_MPI
  if (!initialised_) throw Error("MPI: not in an MPI job");
  return wait_for(MPI_ANY_SOURCE, tag).MPI_SOURCE;
#else
  (void)tag;
  throw Error("MPI: this build has no MPI");
#endif
}

void MpiSession::abort(const std::string& why) {
  std::fprintf(stderr, "rank %d: %s\n", rank_, why.c_str());
  std::fflush(stderr);
#ifdef REGIST3R_HAVE_MPI
  if (initialised_) MPI_Abort(MPI_COMM_WORLD, 1);
#endif
  std::_Exit(1);
}

}  // namespace r3
