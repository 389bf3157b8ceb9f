#pragma once
// Versioned binary checkpoints of a running job (issue 6): the whole core state at a safe point, so
// that another process resumes the job and computes, bit for bit, the same remaining samples and
// outcome as the uninterrupted run.
//
// Encoding: little endian throughout (BinaryWriter / BinaryReader below). Fixed-width integers,
// doubles by their IEEE-754 bit pattern (so every value comes back exactly), strings and vectors as
// a u64 count followed by the elements. A bool is one byte 0/1.
//
// Blob layout (format version 2; 1 kept a stress-controlled wall's integral as summed errors [Pa]):
//
//   offset  size  field
//        0     8  magic "DEMCKPT\0"            what this is (refuse anything else early)
//        8     4  u32 format version (= 2)     refuse blobs of another layout, saying which
//       12     8  u64 payload length           a truncated or padded blob is caught before parsing
//       20     8  u64 FNV-1a 64 of the payload a flipped bit anywhere in the payload is caught
//       28     .  payload
//
// Payload (written by run_job, see job.cpp):
//   1. u64 spec fingerprint: FNV-1a 64 of a canonical field-by-field encoding of every JobSpec field
//      that affects results (kind, material, sample without threads, refd, rd, rd_at when sigma3, sigma3, bounds with
//      their path, bounds_given, isotropic, triaxial, the packing text). A blob of another spec is
//      refused ("checkpoint of another job spec"); the thread count is not part of it, so a job may resume on another thread count.
//   2. CheckpointInfo: string stage label, i64 step (job steps so far), i64 samples emitted. First in
//      the payload so read_checkpoint_info need not parse the rest.
//   3. Job-level state: which stage runs (u32), steps of the finished stages, the outcome so far
//      (bounds and whether they were found/known, the prepared SampleResult, the IsotropicResult,
//      packing element count; for a job with rd_at Sigma3, after them, the preparations tried so far
//      and the running one's target RD: issue 20, a layout only such a job has, so the checkpoints of
//      every other spec are as they were in version 2): what run_job would otherwise have kept in
//      local variables.
//   4. The running protocol's state: its loop variables at the safe point (REFD: position in the
//      friction sequence, path so far, the runner's base radii, log scale, growth stiffness, step
//      count, phase; isotropic: steps; triaxial: reference lengths, ramp, cycle phase, samples so
//      far, ...), so its loop restarts exactly where it stopped.
//   5. The Simulation (Simulation::save_state): everything that influences a future step (material
//      and contact parameters, templates, walls with servo state, dt, skin, time, steps, element and
//      sphere arrays, the neighbor list with its contact history, the last pair forces).
//
// Safe points are at the end of an iteration of a protocol's outer loop (every 50 steps in REFD, 100
// in isotropic compression and triaxial shear), where no state lives outside the structures above.
#include <bit>
#include <cstdint>
#include <cstring>
#include <functional>
#include <stdexcept>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

namespace dem {

/// A checkpoint that cannot be used: corrupt, truncated, another format version, another job.
class CheckpointError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

inline constexpr std::uint32_t kCheckpointFormatVersion = 3;
inline constexpr char kCheckpointMagic[8] = {'D', 'E', 'M', 'C', 'K', 'P', 'T', '\0'};
inline constexpr std::size_t kCheckpointHeaderBytes = 28;

/// FNV-1a 64 over bytes, continuing from `hash` (the offset basis by default).
std::uint64_t fnv1a64(const void* data, std::size_t size, std::uint64_t hash = 14695981039346656037ull);

/// Appends little-endian values to a byte string.
class BinaryWriter {
 public:
  void u8(std::uint8_t v) { buf_.push_back(static_cast<char>(v)); }
  void boolean(bool v) { u8(v ? 1 : 0); }
  void u32(std::uint32_t v) { put_le(v); }
  void i32(std::int32_t v) { put_le(static_cast<std::uint32_t>(v)); }
  void u64(std::uint64_t v) { put_le(v); }
  void i64(std::int64_t v) { put_le(static_cast<std::uint64_t>(v)); }
  void f64(double v) { put_le(std::bit_cast<std::uint64_t>(v)); }
  void str(std::string_view s) {
    u64(s.size());
    buf_.append(s.data(), s.size());
  }
  /// count, then the doubles.
  void f64s(const double* v, std::size_t n);
  void f64_vector(const std::vector<double>& v) { f64s(v.data(), v.size()); }
  void i32_vector(const std::vector<int>& v);
  void u8_vector(const std::vector<unsigned char>& v);
  void raw(const void* data, std::size_t n) { buf_.append(static_cast<const char*>(data), n); }
  /// A vector of records made only of doubles (Vec3, Quat, ...): count of doubles, then the doubles.
  template <class T>
  void f64_records(const std::vector<T>& v) {
    static_assert(sizeof(T) % sizeof(double) == 0, "a record of doubles only");
    f64s(reinterpret_cast<const double*>(v.data()), v.size() * (sizeof(T) / sizeof(double)));
  }

  const std::string& bytes() const { return buf_; }
  std::string take() { return std::move(buf_); }
  std::size_t size() const { return buf_.size(); }
  void reserve(std::size_t n) { buf_.reserve(n); }

 private:
  template <class U>
  void put_le(U v) {
    char b[sizeof(U)];
    for (std::size_t k = 0; k < sizeof(U); ++k) b[k] = static_cast<char>((v >> (8 * k)) & 0xff);
    buf_.append(b, sizeof(U));
  }
  std::string buf_;
};

/// Reads what BinaryWriter wrote, from a view of bytes that must outlive the reader. Every read is
/// bounds-checked: truncation or an absurd length (more elements than bytes left) throws
/// CheckpointError naming `what`, never reads out of range.
class BinaryReader {
 public:
  explicit BinaryReader(std::string_view bytes) : data_(bytes) {}

  std::uint8_t u8(const char* what = "u8");
  bool boolean(const char* what = "bool");
  std::uint32_t u32(const char* what = "u32") { return get_le<std::uint32_t>(what); }
  std::int32_t i32(const char* what = "i32") { return static_cast<std::int32_t>(get_le<std::uint32_t>(what)); }
  std::uint64_t u64(const char* what = "u64") { return get_le<std::uint64_t>(what); }
  std::int64_t i64(const char* what = "i64") { return static_cast<std::int64_t>(get_le<std::uint64_t>(what)); }
  double f64(const char* what = "f64") { return std::bit_cast<double>(get_le<std::uint64_t>(what)); }
  std::string str(const char* what = "string");
  /// A count for `elem_bytes`-byte elements that follow: throws unless they fit in what is left.
  std::size_t count(std::size_t elem_bytes, const char* what);
  /// Reads `n` doubles into out (n known to the caller, not prefixed).
  void f64s_into(double* out, std::size_t n, const char* what);
  std::vector<double> f64_vector(const char* what = "double vector");
  std::vector<int> i32_vector(const char* what = "int vector");
  std::vector<unsigned char> u8_vector(const char* what = "byte vector");
  void raw(void* out, std::size_t n, const char* what);
  /// Reads what BinaryWriter::f64_records wrote into v (resized).
  template <class T>
  void f64_records(std::vector<T>& v, const char* what) {
    static_assert(sizeof(T) % sizeof(double) == 0, "a record of doubles only");
    constexpr std::size_t k = sizeof(T) / sizeof(double);
    const std::size_t n = count(sizeof(double), what);
    if (n % k != 0) throw CheckpointError(std::string("checkpoint corrupt: ") + what + ": bad record count");
    v.resize(n / k);
    f64s_into(reinterpret_cast<double*>(v.data()), n, what);
  }
  /// Throws CheckpointError("checkpoint corrupt: <what>") unless ok.
  static void check(bool ok, const std::string& what) {
    if (!ok) throw CheckpointError("checkpoint corrupt: " + what);
  }

  std::size_t remaining() const { return data_.size() - pos_; }
  std::size_t position() const { return pos_; }
  /// Throws CheckpointError unless everything was read (trailing bytes mean a bad blob).
  void expect_end(const char* what) const;

 private:
  void need(std::size_t n, const char* what) const;
  template <class U>
  U get_le(const char* what) {
    need(sizeof(U), what);
    U v = 0;
    for (std::size_t k = 0; k < sizeof(U); ++k)
      v |= static_cast<U>(static_cast<unsigned char>(data_[pos_ + k])) << (8 * k);
    pos_ += sizeof(U);
    return v;
  }
  std::string_view data_;
  std::size_t pos_ = 0;
};

/// Wraps a payload in the header (magic, version, length, FNV-1a 64 checksum).
std::string seal_checkpoint(const std::string& payload);
/// Checks the header of a blob (magic, version, length, checksum) and returns a view of its payload
/// (into `blob`). Throws CheckpointError saying what is wrong.
std::string_view open_checkpoint(const std::string& blob);

/// What a resumable protocol (find_porosity_bounds, prepare_sample, compress_isotropically,
/// run_triaxial) needs from its caller to take and resume checkpoints. Default: neither.
struct Resumable {
  /// Called at every safe point with the protocol's steps so far, the samples it has emitted, and a
  /// function that writes the protocol's whole state (its variables, then its Simulation). The
  /// callee decides whether to take a checkpoint; it may throw to stop the protocol.
  std::function<void(long steps, long samples, const std::function<void(BinaryWriter&)>& write_state)> safe_point;
  /// Non-null: the protocol continues from the state at the reader's position (written by the same
  /// protocol's write_state) instead of starting afresh.
  BinaryReader* resume = nullptr;
};

}  // namespace dem
