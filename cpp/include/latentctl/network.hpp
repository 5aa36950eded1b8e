#pragma once
/// \file network.hpp
/// The learned stability oracle evaluated in C++ (Eigen, float32 like torch), without torch: a chain of
/// dense layers with optional ELU, applied to standardised x, ending in one logit -> sigmoid.
/// For the latent model the chain is encoder (2 x ELU layers) -> posterior mean -> stability head (3 x ELU
/// layers -> logit); for the input-space classifier trunk (3 x ELU layers) -> logit. Exported from a trained
/// run by `latentctl export` (python/latentctl/export.py) to a small binary file.

#include <Eigen/Core>

#include <string>
#include <vector>

namespace latentctl {

struct DenseLayer {
  Eigen::MatrixXf weight;  ///< (out, in)
  Eigen::VectorXf bias;    ///< (out)
  bool elu = false;        ///< ELU(alpha = 1) after the affine map
};

class NetworkOracle {
 public:
  /// \throws std::invalid_argument if the shapes do not chain, or the last layer has more than one output.
  NetworkOracle(std::vector<DenseLayer> layers, Eigen::VectorXf mean, Eigen::VectorXf std);

  /// Read a file written by `latentctl export` ("LCNET001" format). \throws std::invalid_argument
  static NetworkOracle load(const std::string& path);
  void save(const std::string& path) const;

  int inputDim() const { return static_cast<int>(mean_.size()); }
  const std::vector<DenseLayer>& layers() const { return layers_; }

  /// Stability probability of each row of X (n x inputDim, row-major, physical units): out (n).
  /// Rows are processed in blocks (matrix-matrix products) on latentctl's threads.
  void probabilities(const float* X, long n, float* out) const;
  float probability(const Eigen::VectorXf& x) const;

 private:
  void forwardBlock(const float* X, long rows, float* out) const;

  std::vector<DenseLayer> layers_;
  Eigen::VectorXf mean_, inv_std_;
  Eigen::Index max_width_ = 0;  // the widest layer (or input): the single-state buffers
};

}  // namespace latentctl
