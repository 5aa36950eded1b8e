/// ctest of the network oracle (network.hpp): probabilities against a network computed by hand and against
/// a double-precision Eigen evaluation of the same layers; the batch call against the single one; the
/// LCNET001 file format against bytes written here from its description; and the rejection of bad input.

#define DOCTEST_CONFIG_IMPLEMENT_WITH_MAIN
#include <doctest/doctest.h>

#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <iterator>
#include <limits>
#include <random>
#include <stdexcept>
#include <string>
#include <vector>

#include "latentctl/network.hpp"
#include "latentctl/parallel.hpp"

using namespace latentctl;

namespace {

DenseLayer layer(const Eigen::MatrixXf& w, const Eigen::VectorXf& b, bool elu) {
  DenseLayer l;
  l.weight = w;
  l.bias = b;
  l.elu = elu;
  return l;
}

/// 2 inputs, mean (1, 2), std (2, 4); W1 = [[1, -1], [0.5, 2]], b1 = (0, -1), ELU; W2 = [[1, 1]], b2 = 0.5.
NetworkOracle handNetwork() {
  Eigen::MatrixXf w1(2, 2), w2(1, 2);
  w1 << 1.0f, -1.0f, 0.5f, 2.0f;
  w2 << 1.0f, 1.0f;
  return NetworkOracle({layer(w1, Eigen::Vector2f(0.0f, -1.0f), true), layer(w2, Eigen::VectorXf::Constant(1, 0.5f), false)},
                       Eigen::Vector2f(1.0f, 2.0f), Eigen::Vector2f(2.0f, 4.0f));
}

double sigmoid(double z) { return 1.0 / (1.0 + std::exp(-z)); }

/// The network in double precision, written out layer by layer.
double reference(const std::vector<DenseLayer>& layers, const Eigen::VectorXd& mean, const Eigen::VectorXd& std,
                 const Eigen::VectorXd& x) {
  Eigen::VectorXd h = (x - mean).cwiseQuotient(std);
  for (const auto& l : layers) {
    Eigen::VectorXd z = l.weight.cast<double>() * h + l.bias.cast<double>();
    if (l.elu)
      for (Eigen::Index i = 0; i < z.size(); ++i) z[i] = z[i] > 0.0 ? z[i] : std::expm1(z[i]);
    h = z;
  }
  return sigmoid(h[0]);
}

struct RandomNet {
  std::vector<DenseLayer> layers;
  Eigen::VectorXf mean, std;
};

/// The latent model's chain, narrowed: encoder 2 x ELU, posterior mean (linear), head 3 x ELU, logit.
const std::vector<std::pair<int, bool>> kLatentShape = {{48, true}, {48, true}, {8, false}, {32, true},
                                                        {32, true}, {32, true}, {1, false}};

/// Random weights (scaled by 1/sqrt(fan-in)) and input statistics for a chain of (rows, elu) layers after d inputs.
RandomNet randomNetwork(int d, std::mt19937& rng, const std::vector<std::pair<int, bool>>& shape = kLatentShape) {
  std::normal_distribution<float> n(0.0f, 1.0f);
  std::uniform_real_distribution<float> u(0.5f, 2.0f);
  RandomNet net;
  int width = d;
  for (const auto& [out, elu] : shape) {
    Eigen::MatrixXf w(out, width);
    Eigen::VectorXf b(out);
    for (int i = 0; i < out; ++i) {
      b[i] = 0.3f * n(rng);
      for (int j = 0; j < width; ++j) w(i, j) = n(rng) / std::sqrt(static_cast<float>(width));
    }
    net.layers.push_back(layer(w, b, elu));
    width = out;
  }
  net.mean.resize(d);
  net.std.resize(d);
  for (int j = 0; j < d; ++j) {
    net.mean[j] = n(rng);
    net.std[j] = u(rng);
  }
  return net;
}

template <class T>
void put(std::string& bytes, const T& value) {
  bytes.append(reinterpret_cast<const char*>(&value), sizeof(T));
}

/// The LCNET001 file of handNetwork(), byte by byte from the format's description: magic, u32 inputs,
/// u32 layers, f32 mean, f32 std, then per layer u32 rows, u32 cols, u32 elu, f32 weights row-major, f32 bias.
std::string handFileBytes() {
  std::string b = "LCNET001";
  put<uint32_t>(b, 2);
  put<uint32_t>(b, 2);
  for (float v : {1.0f, 2.0f, 2.0f, 4.0f}) put(b, v);
  put<uint32_t>(b, 2);
  put<uint32_t>(b, 2);
  put<uint32_t>(b, 1);
  for (float v : {1.0f, -1.0f, 0.5f, 2.0f, 0.0f, -1.0f}) put(b, v);
  put<uint32_t>(b, 1);
  put<uint32_t>(b, 2);
  put<uint32_t>(b, 0);
  for (float v : {1.0f, 1.0f, 0.5f}) put(b, v);
  return b;
}

std::string tempPath(const std::string& name) {
  const char* dir = std::getenv("TMPDIR");
  return std::string(dir && *dir ? dir : "/tmp") + "/latentctl_test_network_" + name + ".lcnet";
}

void writeFile(const std::string& path, const std::string& bytes) {
  std::ofstream out(path, std::ios::binary);
  out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
  REQUIRE(out.good());
}

std::string readFile(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
}

/// The three hand-computed points: z = (x - mean) / std, h = ELU(W1 z + b1), logit = W2 h + b2.
void checkHandPoints(const NetworkOracle& net) {
  // x = (3, 6): z = (1, 1), W1 z + b1 = (0, 1.5), logit = 2.
  CHECK(net.probability(Eigen::Vector2f(3.0f, 6.0f)) == doctest::Approx(sigmoid(2.0)).epsilon(1e-6));
  // x = (1, 2): z = 0, W1 z + b1 = (0, -1), ELU -> (0, e^-1 - 1), logit = e^-1 - 0.5.
  CHECK(net.probability(Eigen::Vector2f(1.0f, 2.0f)) == doctest::Approx(sigmoid(std::exp(-1.0) - 0.5)).epsilon(1e-6));
  // x = (-1, 10): z = (-1, 2), W1 z + b1 = (-3, 2.5), logit = e^-3 - 1 + 2.5 + 0.5 = 2 + e^-3.
  CHECK(net.probability(Eigen::Vector2f(-1.0f, 10.0f)) == doctest::Approx(sigmoid(2.0 + std::exp(-3.0))).epsilon(1e-6));
}

}  // namespace

TEST_CASE("a two-layer network computed by hand") {
  const NetworkOracle net = handNetwork();
  CHECK(net.inputDim() == 2);
  checkHandPoints(net);
  // The same points in one batch call.
  const float X[6] = {3.0f, 6.0f, 1.0f, 2.0f, -1.0f, 10.0f};
  float p[3];
  net.probabilities(X, 3, p);
  CHECK(p[0] == doctest::Approx(sigmoid(2.0)).epsilon(1e-6));
  CHECK(p[1] == doctest::Approx(sigmoid(std::exp(-1.0) - 0.5)).epsilon(1e-6));
  CHECK(p[2] == doctest::Approx(sigmoid(2.0 + std::exp(-3.0))).epsilon(1e-6));
}

TEST_CASE("saturated logits give probabilities 0 and 1, never NaN") {
  // logit = 400 (x - 0) with x = +-1: sigmoid(+-400).
  Eigen::MatrixXf w(1, 1);
  w << 400.0f;
  const NetworkOracle net({layer(w, Eigen::VectorXf::Zero(1), false)}, Eigen::VectorXf::Zero(1), Eigen::VectorXf::Ones(1));
  const float X[4] = {1.0f, -1.0f, 0.0f, 1e-3f};
  float p[4];
  net.probabilities(X, 4, p);
  CHECK(p[0] == 1.0f);
  CHECK(p[1] == 0.0f);
  CHECK(p[2] == 0.5f);
  CHECK(p[3] == doctest::Approx(sigmoid(0.4)).epsilon(1e-6));
}

TEST_CASE("a latent-model-shaped network against a double-precision evaluation; batch == single") {
  std::mt19937 rng(2024);
  const int d = 19;
  const RandomNet spec = randomNetwork(d, rng);
  const NetworkOracle net(spec.layers, spec.mean, spec.std);
  const long n = 5000;  // ten blocks of 512 rows (the last one partial), on several threads
  std::normal_distribution<float> g(0.0f, 1.0f);
  std::vector<float> X(n * d);
  for (long i = 0; i < n; ++i)
    for (int j = 0; j < d; ++j) X[i * d + j] = spec.mean[j] + 2.0f * spec.std[j] * g(rng);
  const int threads_before = numThreads();
  for (int threads : {1, 3}) {
    CAPTURE(threads);
    setNumThreads(threads);
    std::vector<float> p(n, -1.0f);
    net.probabilities(X.data(), n, p.data());
    double worst_ref = 0.0, worst_single = 0.0;
    int positive = 0;
    for (long i = 0; i < n; ++i) {
      const Eigen::Map<const Eigen::VectorXf> x(&X[i * d], d);
      const double ref = reference(spec.layers, spec.mean.cast<double>(), spec.std.cast<double>(), x.cast<double>());
      worst_ref = std::max(worst_ref, std::abs(p[i] - ref));
      if (i % 7 == 0) worst_single = std::max(worst_single, static_cast<double>(std::abs(p[i] - net.probability(x))));
      positive += ref > 0.5;
    }
    INFO("largest |p - p_ref| ", worst_ref, ", largest |batch - single| ", worst_single);
    CHECK(worst_ref < 2e-6);
    CHECK(worst_single < 1e-6);
    CHECK(positive > n / 10);  // both classes present: the check is not of a constant
    CHECK(positive < n - n / 10);
  }
  setNumThreads(threads_before);
}

TEST_CASE("one state through a layer of every width up to two register blocks and beyond") {
  // With AVX-512 the single-state path keeps the sums of 16 rows in a register, 256 rows a block: every
  // width from 1 to 530 covers 0-15 registers after 0, 1 or 2 whole blocks, exact multiples of 256, and
  // tails of 1-15 rows. Each width is a hidden ELU layer between a 23-input layer of 40 rows and the logit,
  // checked on 8 states against a double-precision evaluation and the batch path.
  std::mt19937 rng(11);
  const int d = 23;
  std::normal_distribution<float> g(0.0f, 1.0f);
  double worst_ref = 0.0, worst_batch = 0.0;
  int worst_width = 0;
  for (int width = 1; width <= 530; ++width) {
    const RandomNet spec = randomNetwork(d, rng, {{40, true}, {width, true}, {1, false}});
    const NetworkOracle net(spec.layers, spec.mean, spec.std);
    const long n = 8;
    std::vector<float> X(n * d), p(n);
    for (long i = 0; i < n; ++i)
      for (int j = 0; j < d; ++j) X[i * d + j] = spec.mean[j] + 2.0f * spec.std[j] * g(rng);
    net.probabilities(X.data(), n, p.data());
    for (long i = 0; i < n; ++i) {
      const Eigen::Map<const Eigen::VectorXf> x(&X[i * d], d);
      const double ref = reference(spec.layers, spec.mean.cast<double>(), spec.std.cast<double>(), x.cast<double>());
      const float single = net.probability(x);
      if (std::abs(single - ref) > worst_ref) worst_ref = std::abs(single - ref), worst_width = width;
      worst_batch = std::max(worst_batch, static_cast<double>(std::abs(single - p[i])));
    }
  }
  INFO("largest |single - p_ref| ", worst_ref, " (width ", worst_width, "), largest |single - batch| ", worst_batch);
  CHECK(worst_ref < 2e-6);
  CHECK(worst_batch < 1e-6);
}

TEST_CASE("one state through the latent model's own widths (256, 64) matches the double reference") {
  std::mt19937 rng(12);
  const int d = 51;
  const RandomNet spec = randomNetwork(d, rng, {{256, true}, {256, true}, {64, false}, {64, true}, {64, true},
                                                {64, true}, {1, false}});
  const NetworkOracle net(spec.layers, spec.mean, spec.std);
  std::normal_distribution<float> g(0.0f, 1.0f);
  double worst = 0.0;
  int positive = 0;
  for (int i = 0; i < 200; ++i) {
    Eigen::VectorXf x(d);
    for (int j = 0; j < d; ++j) x[j] = spec.mean[j] + 2.0f * spec.std[j] * g(rng);
    const double ref = reference(spec.layers, spec.mean.cast<double>(), spec.std.cast<double>(), x.cast<double>());
    worst = std::max(worst, std::abs(net.probability(x) - ref));
    positive += ref > 0.5;
  }
  INFO("largest |single - p_ref| ", worst);
  CHECK(worst < 2e-6);
  CHECK(positive > 20);  // both classes present
  CHECK(positive < 180);
}

TEST_CASE("the LCNET001 file format, as described, loads; save writes the same bytes") {
  const std::string path = tempPath("hand"), saved = tempPath("saved");
  writeFile(path, handFileBytes());
  const NetworkOracle loaded = NetworkOracle::load(path);
  REQUIRE(loaded.layers().size() == 2);
  CHECK(loaded.layers()[0].elu);
  CHECK_FALSE(loaded.layers()[1].elu);
  CHECK(loaded.layers()[0].weight(0, 1) == -1.0f);  // row-major on file: (0, 1) is the second float
  CHECK(loaded.layers()[0].weight(1, 0) == 0.5f);
  checkHandPoints(loaded);
  handNetwork().save(saved);
  CHECK(readFile(saved) == handFileBytes());
  // A round trip of a larger network keeps every probability bit for bit.
  std::mt19937 rng(5);
  const RandomNet spec = randomNetwork(7, rng);
  const NetworkOracle net(spec.layers, spec.mean, spec.std);
  net.save(saved);
  const NetworkOracle back = NetworkOracle::load(saved);
  std::normal_distribution<float> g(0.0f, 1.0f);
  for (int i = 0; i < 50; ++i) {
    Eigen::VectorXf x(7);
    for (int j = 0; j < 7; ++j) x[j] = g(rng);
    CHECK(back.probability(x) == net.probability(x));
  }
  std::remove(path.c_str());
  std::remove(saved.c_str());
}

TEST_CASE("bad networks are rejected") {
  Eigen::MatrixXf w1 = Eigen::MatrixXf::Ones(3, 2), w2 = Eigen::MatrixXf::Ones(1, 3);
  const Eigen::VectorXf b1 = Eigen::VectorXf::Zero(3), b2 = Eigen::VectorXf::Zero(1);
  const Eigen::VectorXf m = Eigen::VectorXf::Zero(2), s = Eigen::VectorXf::Ones(2);
  CHECK_NOTHROW(NetworkOracle({layer(w1, b1, true), layer(w2, b2, false)}, m, s));
  CHECK_THROWS_AS(NetworkOracle({}, m, s), std::invalid_argument);
  CHECK_THROWS_AS(NetworkOracle({layer(w2, b2, false)}, m, s), std::invalid_argument);                  // does not chain
  CHECK_THROWS_AS(NetworkOracle({layer(w1, b1, true)}, m, s), std::invalid_argument);                   // 3 outputs
  CHECK_THROWS_AS(NetworkOracle({layer(w1, b2, true), layer(w2, b2, false)}, m, s), std::invalid_argument);  // bias
  CHECK_THROWS_AS(NetworkOracle({layer(w1, b1, true), layer(w2, b2, false)}, m, Eigen::VectorXf::Ones(3)),
                  std::invalid_argument);
  CHECK_THROWS_AS(NetworkOracle({layer(w1, b1, true), layer(w2, b2, false)}, m, Eigen::Vector2f(1.0f, 0.0f)),
                  std::invalid_argument);
  Eigen::MatrixXf bad = w1;
  bad(1, 1) = std::numeric_limits<float>::quiet_NaN();
  CHECK_THROWS_AS(NetworkOracle({layer(bad, b1, true), layer(w2, b2, false)}, m, s), std::invalid_argument);
  CHECK_THROWS_AS(NetworkOracle({layer(w1, b1, true), layer(w2, b2, false)},
                                Eigen::Vector2f(0.0f, std::numeric_limits<float>::infinity()), s),
                  std::invalid_argument);
  const NetworkOracle net({layer(w1, b1, true), layer(w2, b2, false)}, m, s);
  CHECK_THROWS_AS(net.probability(Eigen::VectorXf::Zero(3)), std::invalid_argument);
}

TEST_CASE("bad network files are rejected with std::invalid_argument") {
  const std::string path = tempPath("bad");
  const std::string good = handFileBytes();
  auto rejects = [&](const std::string& bytes) {
    writeFile(path, bytes);
    CHECK_THROWS_AS(NetworkOracle::load(path), std::invalid_argument);
  };
  CHECK_THROWS_AS(NetworkOracle::load(tempPath("does_not_exist")), std::invalid_argument);
  rejects("");
  rejects(std::string("LCNET002") + good.substr(8));                // magic
  rejects(good.substr(0, good.size() - 4));                         // truncated in the last bias
  rejects(good.substr(0, 20));                                      // truncated in the statistics
  rejects(good + std::string("\0\0\0\0", 4));                       // trailing bytes
  std::string no_inputs = good;
  no_inputs.replace(8, 4, std::string("\0\0\0\0", 4));              // d = 0
  rejects(no_inputs);
  // The first layer's header is at byte 32 (8 magic + 2 x 4 sizes + 4 x 4 statistics): rows, cols, elu.
  std::string elu2 = good;
  elu2[40] = 2;                                                     // elu flag 2
  rejects(elu2);
  std::string huge = good;
  const uint32_t rows = 0x40000000u;                                // a layer declaring 2^30 x 2 floats
  huge.replace(32, 4, reinterpret_cast<const char*>(&rows), 4);
  rejects(huge);
  // A well-formed file whose first layer (2 x 3) does not take the 2 inputs.
  std::string unchained = "LCNET001";
  put<uint32_t>(unchained, 2);
  put<uint32_t>(unchained, 1);
  for (float v : {0.0f, 0.0f, 1.0f, 1.0f}) put(unchained, v);
  put<uint32_t>(unchained, 1);
  put<uint32_t>(unchained, 3);
  put<uint32_t>(unchained, 0);
  for (float v : {1.0f, 1.0f, 1.0f, 0.0f}) put(unchained, v);
  rejects(unchained);
  std::remove(path.c_str());
}
