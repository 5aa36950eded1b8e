/// \file network.cpp

#include "latentctl/network.hpp"

#include <cstdint>
#include <cstring>
#include <fstream>
#include <stdexcept>

#ifdef __AVX512F__
#include <immintrin.h>
#endif

#include "latentctl/parallel.hpp"

namespace latentctl {

namespace {
constexpr char kMagic[8] = {'L', 'C', 'N', 'E', 'T', '0', '0', '1'};
constexpr long kBlock = 64;  // rows per matrix-matrix block: its activations stay in L1/L2 (measured: 64 beats 128-512)

/// Reads a network file, checking every declared size against the bytes left before allocating for it.
class Reader {
 public:
  explicit Reader(const std::string& path) : path_(path), in_(path, std::ios::binary | std::ios::ate) {
    if (!in_) throw std::invalid_argument("network file not found: '" + path + "'");
    left_ = static_cast<uint64_t>(in_.tellg());
    in_.seekg(0);
  }
  /// Fail unless `count` items of T are left in the file.
  template <class T>
  void require(uint64_t count, const char* what) const {
    if (count > left_ / sizeof(T))
      throw std::invalid_argument("network file '" + path_ + "' is truncated or declares a " + what + " larger than "
                                  "the file (" + std::to_string(count * sizeof(T)) + " bytes needed, " +
                                  std::to_string(left_) + " left)");
  }
  template <class T>
  void read(T* data, uint64_t count, const char* what) {
    require<T>(count, what);
    in_.read(reinterpret_cast<char*>(data), static_cast<std::streamsize>(count * sizeof(T)));
    if (!in_) throw std::invalid_argument("network file '" + path_ + "' could not be read");
    left_ -= count * sizeof(T);
  }
  uint64_t left() const { return left_; }

 private:
  std::string path_;
  std::ifstream in_;
  uint64_t left_ = 0;
};

#ifdef __AVX512F__
/// AVX-512 has 32 vector registers: 16 accumulators of 16 floats leave room for the broadcast and the
/// weights. (An AVX2 build, 16 registers, keeps Eigen's GEMV: 12 accumulators there measured 10 % slower.)
constexpr int kLanes = 16, kAccumulators = 16;

/// y = W x + b on NA * 16 rows of a column-major W (leading dimension ld): the rows' sums stay in NA
/// registers while the columns stream through, one broadcast and NA fused multiply-adds per column. (Eigen's
/// GEMV re-reads and re-writes its partial sums; on one state this is 1.5x faster, bounded by the weights'
/// stream from L2.) Each sum is b + w_0 x_0 + w_1 x_1 + ... in column order.
/// (The loops over the NA registers are unrolled by pragma: GCC unrolls them by itself only at -O3, and at
/// -O2 the sums would live on the stack, slower than Eigen.)
template <int NA>
void gemvRegisters(const float* W, long ld, long cols, const float* x, const float* b, float* y) {
  __m512 acc[NA];
#pragma GCC unroll 16
  for (int i = 0; i < NA; ++i) acc[i] = _mm512_loadu_ps(b + kLanes * i);
  for (long j = 0; j < cols; ++j) {
    const __m512 xj = _mm512_set1_ps(x[j]);
    const float* column = W + j * ld;
#pragma GCC unroll 16
    for (int i = 0; i < NA; ++i) acc[i] = _mm512_fmadd_ps(_mm512_loadu_ps(column + kLanes * i), xj, acc[i]);
  }
#pragma GCC unroll 16
  for (int i = 0; i < NA; ++i) _mm512_storeu_ps(y + kLanes * i, acc[i]);
}

/// gemvRegisters<na> for a run-time na in [1, NA] (affine never asks for another).
template <int NA>
void gemvRegisters(int na, const float* W, long ld, long cols, const float* x, const float* b, float* y) {
  static_assert(NA >= 1);
  if (na == NA) return gemvRegisters<NA>(W, ld, cols, x, b, y);
  if constexpr (NA > 1) return gemvRegisters<NA - 1>(na, W, ld, cols, x, b, y);
  throw std::logic_error("gemvRegisters: " + std::to_string(na) + " registers asked, 1-" + std::to_string(NA) +
                         " available");
}
#endif

/// y (rows) = W x + b for one state.
void affine(const DenseLayer& l, const float* x, float* y) {
  const long rows = l.weight.rows(), cols = l.weight.cols();
  long done = 0;
#ifdef __AVX512F__
  constexpr long block = kLanes * kAccumulators;
  for (; done + block <= rows; done += block)
    gemvRegisters<kAccumulators>(l.weight.data() + done, rows, cols, x, l.bias.data() + done, y + done);
  if (const int na = static_cast<int>((rows - done) / kLanes); na > 0) {
    gemvRegisters<kAccumulators - 1>(na, l.weight.data() + done, rows, cols, x, l.bias.data() + done, y + done);
    done += static_cast<long>(na) * kLanes;
  }
#endif
  if (done < rows) {  // the rows short of a register (all of them without AVX-512): Eigen's GEMV
    Eigen::Map<Eigen::VectorXf> tail(y + done, rows - done);
    tail.noalias() = l.weight.bottomRows(rows - done) * Eigen::Map<const Eigen::VectorXf>(x, cols);
    tail += l.bias.tail(rows - done);
  }
}

void checkPath(const std::string& path) {
  if (path.find('\0') != std::string::npos)
    throw std::invalid_argument("a network file path must not contain NUL characters");
}
}  // namespace

NetworkOracle::NetworkOracle(std::vector<DenseLayer> layers, Eigen::VectorXf mean, Eigen::VectorXf std)
    : layers_(std::move(layers)), mean_(std::move(mean)) {
  if (layers_.empty()) throw std::invalid_argument("a network needs at least one layer");
  if (std.size() != mean_.size()) throw std::invalid_argument("mean and std must have the same size");
  if ((std.array() <= 0.0f).any()) throw std::invalid_argument("std must be positive");
  inv_std_ = std.cwiseInverse();
  Eigen::Index width = mean_.size();
  for (size_t k = 0; k < layers_.size(); ++k) {
    const auto& l = layers_[k];
    if (l.weight.cols() != width || l.bias.size() != l.weight.rows())
      throw std::invalid_argument("layer " + std::to_string(k) + " does not chain: weight " +
                                  std::to_string(l.weight.rows()) + "x" + std::to_string(l.weight.cols()) +
                                  " after width " + std::to_string(width));
    width = l.weight.rows();
  }
  if (width != 1) throw std::invalid_argument("the last layer must give one logit");
  max_width_ = mean_.size();
  for (const auto& l : layers_) max_width_ = std::max(max_width_, l.weight.rows());
  // NaN or infinite parameters would make every probability NaN (or a constant) without a word.
  if (!mean_.allFinite() || !std.allFinite()) throw std::invalid_argument("mean and std must be finite");
  for (size_t k = 0; k < layers_.size(); ++k)
    if (!layers_[k].weight.allFinite() || !layers_[k].bias.allFinite())
      throw std::invalid_argument("layer " + std::to_string(k) + " has NaN or infinite weights or biases");
}

void NetworkOracle::forwardBlock(const float* X, long rows, float* out) const {
  using RowMat = Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
  // ELU(x) = max(x, 0) + (exp(min(x, 0)) - 1): exactly x above zero and exp(x) - 1 below, branch-free and
  // vectorised. (Eigen 3.4's select is a scalar loop with a branch per element, whose mispredictions made a
  // state's cost depend on its values: 4.3 us repeated, 7.3 us over varying states.)
  auto elu = [](auto&& a) { a = a.cwiseMax(0.0f) + ((a.cwiseMin(0.0f).array().exp() - 1.0f).matrix()); };
  if (rows == 1) {  // one state: matrix-vector products (the weights streamed once from cache) into two
    // buffers of the widest layer, kept per thread (no allocation once a thread has seen this width)
    thread_local Eigen::VectorXf a, b;
    if (a.size() < max_width_) a.resize(max_width_);
    if (b.size() < max_width_) b.resize(max_width_);
    const Eigen::Index width = mean_.size();
    a.head(width) = (Eigen::Map<const Eigen::VectorXf>(X, width) - mean_).cwiseProduct(inv_std_);
    for (const auto& l : layers_) {
      affine(l, a.data(), b.data());
      if (l.elu) elu(b.head(l.weight.rows()));
      a.swap(b);
    }
    out[0] = 1.0f / (1.0f + std::exp(-a[0]));
    return;
  }
  const Eigen::Map<const RowMat> x(X, rows, mean_.size());
  // Columns are samples: H (width x rows).
  Eigen::MatrixXf h = ((x.rowwise() - mean_.transpose()).array().rowwise() * inv_std_.transpose().array()).transpose();
  Eigen::MatrixXf next;
  for (const auto& l : layers_) {
    next.noalias() = l.weight * h;
    next.colwise() += l.bias;
    if (l.elu) elu(next);  // vectorised
    h.swap(next);
  }
  for (long i = 0; i < rows; ++i) out[i] = 1.0f / (1.0f + std::exp(-h(0, i)));
}

void NetworkOracle::probabilities(const float* X, long n, float* out) const {
  const long blocks = (n + kBlock - 1) / kBlock;
  const long d = mean_.size();
  parallelFor(blocks, [&](long b0, long b1) {
    for (long b = b0; b < b1; ++b) {
      const long start = b * kBlock, rows = std::min(kBlock, n - start);
      forwardBlock(X + start * d, rows, out + start);
    }
  }, /*min_chunk=*/2);  // from 128 rows on, both threads
}

float NetworkOracle::probability(const Eigen::VectorXf& x) const {
  if (x.size() != mean_.size()) throw std::invalid_argument("x has the wrong size");
  float p = 0.0f;
  forwardBlock(x.data(), 1, &p);
  return p;
}

void NetworkOracle::save(const std::string& path) const {
  checkPath(path);
  std::ofstream out(path, std::ios::binary);
  if (!out) throw std::invalid_argument("cannot write '" + path + "'");
  out.write(kMagic, 8);
  const uint32_t d = static_cast<uint32_t>(mean_.size()), nl = static_cast<uint32_t>(layers_.size());
  out.write(reinterpret_cast<const char*>(&d), 4);
  out.write(reinterpret_cast<const char*>(&nl), 4);
  const Eigen::VectorXf std = inv_std_.cwiseInverse();
  out.write(reinterpret_cast<const char*>(mean_.data()), d * 4);
  out.write(reinterpret_cast<const char*>(std.data()), d * 4);
  for (const auto& l : layers_) {
    const uint32_t rows = static_cast<uint32_t>(l.weight.rows()), cols = static_cast<uint32_t>(l.weight.cols());
    const uint32_t elu = l.elu ? 1 : 0;
    out.write(reinterpret_cast<const char*>(&rows), 4);
    out.write(reinterpret_cast<const char*>(&cols), 4);
    out.write(reinterpret_cast<const char*>(&elu), 4);
    const Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor> w = l.weight;
    out.write(reinterpret_cast<const char*>(w.data()), static_cast<std::streamsize>(rows) * cols * 4);
    out.write(reinterpret_cast<const char*>(l.bias.data()), rows * 4);
  }
  if (!out) throw std::invalid_argument("failed writing '" + path + "'");
}

NetworkOracle NetworkOracle::load(const std::string& path) {
  checkPath(path);
  Reader in(path);
  char magic[8];
  in.require<char>(8, "header");
  in.read(magic, 8, "header");
  if (std::memcmp(magic, kMagic, 8) != 0)
    throw std::invalid_argument("'" + path + "' is not a latentctl network file (expected LCNET001)");
  uint32_t d = 0, nl = 0;
  in.read(&d, 1, "header");
  in.read(&nl, 1, "header");
  if (d == 0 || nl == 0) throw std::invalid_argument("'" + path + "' has an invalid header (no inputs or no layers)");
  in.require<float>(2 * static_cast<uint64_t>(d), "input statistics");
  Eigen::VectorXf mean(d), std(d);
  in.read(mean.data(), d, "input statistics");
  in.read(std.data(), d, "input statistics");
  in.require<uint32_t>(3 * static_cast<uint64_t>(nl), "layer count");
  std::vector<DenseLayer> layers(nl);
  for (auto& l : layers) {
    uint32_t rows = 0, cols = 0, elu = 0;
    in.read(&rows, 1, "layer");
    in.read(&cols, 1, "layer");
    in.read(&elu, 1, "layer");
    if (rows == 0 || cols == 0 || elu > 1) throw std::invalid_argument("'" + path + "' has an invalid layer header");
    in.require<float>(static_cast<uint64_t>(rows) * cols + rows, "layer");  // before allocating
    Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor> w(rows, cols);
    in.read(w.data(), static_cast<uint64_t>(rows) * cols, "layer");
    l.weight = w;
    l.bias.resize(rows);
    in.read(l.bias.data(), rows, "layer");
    l.elu = elu != 0;
  }
  if (in.left() != 0)
    throw std::invalid_argument("'" + path + "' has " + std::to_string(in.left()) + " trailing bytes after its last layer");
  return NetworkOracle(std::move(layers), mean, std);
}

}  // namespace latentctl
