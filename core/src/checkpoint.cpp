#include "dem/checkpoint.hpp"

#include <bit>

namespace dem {

namespace {
constexpr bool kLittle = std::endian::native == std::endian::little;
}

std::uint64_t fnv1a64(const void* data, std::size_t size, std::uint64_t hash) {
  const auto* p = static_cast<const unsigned char*>(data);
  for (std::size_t k = 0; k < size; ++k) {
    hash ^= p[k];
    hash *= 1099511628211ull;
  }
  return hash;
}

void BinaryWriter::f64s(const double* v, std::size_t n) {
  u64(n);
  if constexpr (kLittle) {
    buf_.append(reinterpret_cast<const char*>(v), n * sizeof(double));
  } else {
    for (std::size_t k = 0; k < n; ++k) f64(v[k]);
  }
}

void BinaryWriter::i32_vector(const std::vector<int>& v) {
  u64(v.size());
  if constexpr (kLittle) {
    buf_.append(reinterpret_cast<const char*>(v.data()), v.size() * sizeof(int));
  } else {
    for (int x : v) i32(x);
  }
}

void BinaryWriter::u8_vector(const std::vector<unsigned char>& v) {
  u64(v.size());
  buf_.append(reinterpret_cast<const char*>(v.data()), v.size());
}

void BinaryReader::need(std::size_t n, const char* what) const {
  if (n > data_.size() - pos_)
    throw CheckpointError(std::string("checkpoint truncated: ") + what + " needs " + std::to_string(n) +
                          " bytes at offset " + std::to_string(pos_) + ", " + std::to_string(data_.size() - pos_) +
                          " left");
}

std::uint8_t BinaryReader::u8(const char* what) {
  need(1, what);
  return static_cast<std::uint8_t>(data_[pos_++]);
}

bool BinaryReader::boolean(const char* what) {
  const std::uint8_t v = u8(what);
  if (v > 1) throw CheckpointError(std::string("checkpoint corrupt: ") + what + " is not a bool (" + std::to_string(v) + ")");
  return v == 1;
}

std::size_t BinaryReader::count(std::size_t elem_bytes, const char* what) {
  const std::uint64_t n = u64(what);
  const std::size_t left = remaining();
  if (elem_bytes > 0 ? n > left / elem_bytes : n > left)
    throw CheckpointError(std::string("checkpoint corrupt or truncated: ") + what + " has " + std::to_string(n) +
                          " elements, only " + std::to_string(left) + " bytes left");
  return static_cast<std::size_t>(n);
}

std::string BinaryReader::str(const char* what) {
  const std::size_t n = count(1, what);
  std::string s(data_.substr(pos_, n));
  pos_ += n;
  return s;
}

void BinaryReader::f64s_into(double* out, std::size_t n, const char* what) {
  if (n > remaining() / sizeof(double)) need(n * sizeof(double), what);  // throws
  if constexpr (kLittle) {
    std::memcpy(out, data_.data() + pos_, n * sizeof(double));
    pos_ += n * sizeof(double);
  } else {
    for (std::size_t k = 0; k < n; ++k) out[k] = f64(what);
  }
}

std::vector<double> BinaryReader::f64_vector(const char* what) {
  std::vector<double> v(count(sizeof(double), what));
  f64s_into(v.data(), v.size(), what);
  return v;
}

std::vector<int> BinaryReader::i32_vector(const char* what) {
  std::vector<int> v(count(4, what));
  if constexpr (kLittle && sizeof(int) == 4) {
    std::memcpy(v.data(), data_.data() + pos_, v.size() * 4);
    pos_ += v.size() * 4;
  } else {
    for (int& x : v) x = i32(what);
  }
  return v;
}

std::vector<unsigned char> BinaryReader::u8_vector(const char* what) {
  std::vector<unsigned char> v(count(1, what));
  std::memcpy(v.data(), data_.data() + pos_, v.size());
  pos_ += v.size();
  return v;
}

void BinaryReader::raw(void* out, std::size_t n, const char* what) {
  need(n, what);
  std::memcpy(out, data_.data() + pos_, n);
  pos_ += n;
}

void BinaryReader::expect_end(const char* what) const {
  if (remaining() != 0)
    throw CheckpointError(std::string("checkpoint corrupt: ") + std::to_string(remaining()) +
                          " unexpected bytes after " + what);
}

std::string seal_checkpoint(const std::string& payload) {
  BinaryWriter w;
  w.reserve(kCheckpointHeaderBytes + payload.size());
  w.raw(kCheckpointMagic, sizeof kCheckpointMagic);
  w.u32(kCheckpointFormatVersion);
  w.u64(payload.size());
  w.u64(fnv1a64(payload.data(), payload.size()));
  w.raw(payload.data(), payload.size());
  return w.take();
}

std::string_view open_checkpoint(const std::string& blob) {
  if (blob.size() < sizeof kCheckpointMagic || std::memcmp(blob.data(), kCheckpointMagic, sizeof kCheckpointMagic) != 0)
    throw CheckpointError("not a checkpoint: wrong magic (expected \"DEMCKPT\\0\")");
  BinaryReader r(blob);
  char magic[8];
  r.raw(magic, 8, "magic");
  const std::uint32_t version = r.u32("header: format version");
  if (version != kCheckpointFormatVersion)
    throw CheckpointError("checkpoint format version " + std::to_string(version) + ": this program reads version " +
                          std::to_string(kCheckpointFormatVersion));
  const std::uint64_t length = r.u64("header: payload length");
  const std::uint64_t checksum = r.u64("header: checksum");
  if (length != r.remaining())
    throw CheckpointError("checkpoint truncated or padded: header says " + std::to_string(length) +
                          " payload bytes, blob has " + std::to_string(r.remaining()));
  const std::string_view payload(blob.data() + kCheckpointHeaderBytes, length);
  if (fnv1a64(payload.data(), payload.size()) != checksum)
    throw CheckpointError("checkpoint corrupt: payload checksum (FNV-1a 64) mismatch");
  return payload;
}

}  // namespace dem
