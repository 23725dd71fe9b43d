#pragma once
// This process's place in an MPI job (`mpirun -n R regist3r ...`): its rank,
// the job's size, and whole messages of bytes between ranks. Started by
// mpirun, the process initialises MPI on first use; started on its own, or in
// a build without MPI (REGIST3R_WITH_MPI off, or no Open MPI found), it is a
// job of one and never touches MPI.
#include <cstdint>
#include <string>
#include <vector>

namespace r3 {

class MpiSession {
 public:
  // The session of this process (MPI initialised here when under mpirun).
  static MpiSession& get();
  // Whether this build can run across processes at all.
  static bool built_with_mpi();

  int rank() const { return rank_; }
  int size() const { return size_; }
  bool distributed() const { return size_ > 1; }

  // Blocking, any length (sent in pieces of at most 1 GiB); `tag` tells
  // message kinds apart. Throws r3::Error naming the peer on failure.
  void send(int to, int tag, const std::vector<uint8_t>& bytes);
  std::vector<uint8_t> receive(int from, int tag);
  // Any rank that sends `tag` next: returns the sender.
  int probe_any(int tag);

  // Ends the whole job: prints "rank R: why" on stderr and aborts every rank
  // (mpirun then names the rank that failed).
  [[noreturn]] void abort(const std::string& why);

  ~MpiSession();

 private:
  MpiSession();
  int rank_ = 0, size_ = 1;
  bool initialised_ = false;
};

}  // namespace r3
