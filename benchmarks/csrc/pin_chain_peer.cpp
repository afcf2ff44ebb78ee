// The compiled Pinocchio peer of a robot file. Pinocchio's Python URDF parser builds the model
// (benchmarks/robots.py); its joints, placements and inertias come here as text, exactly as
// Pinocchio chose them (RX/RY/RZ for axis-aligned revolute joints, RevoluteUnaligned otherwise,
// prismatic likewise), and aba and computeMinverse + nonLinearEffects are timed per sample.
// Usage: pin_chain_peer N MODEL.txt (the text of pin_model_text.hpp).
// Prints: "nv <n>", "aba_ns <median>", "minv_nle_ns <median>".
#include <pinocchio/multibody.hpp>
#include <pinocchio/algorithm/aba.hpp>
#include <pinocchio/algorithm/rnea.hpp>
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <vector>

#include "pin_model_text.hpp"

int main(int argc, char **argv) {
  if (argc != 3) {
    std::fprintf(stderr, "usage: %s N MODEL.txt\n", argv[0]);
    return 2;
  }
  const long N = std::atol(argv[1]);
  pinocchio::Model model = read_model_text(argv[2]);
  pinocchio::Data data(model);
  Eigen::VectorXd q(model.nq), v(model.nv), tau(model.nv);
  std::vector<double> t1(N), t2(N);
  double sink = 0;
  for (long k = 0; k < N; k++) {
    for (int i = 0; i < model.nv; i++) { q[i] = 0.1 + 0.05 * i + 1e-6 * k; v[i] = 0.2 - 0.1 * i; tau[i] = 1.0; }
    auto a = std::chrono::steady_clock::now();
    pinocchio::aba(model, data, q, v, tau);
    auto b = std::chrono::steady_clock::now();
    pinocchio::computeMinverse(model, data, q);
    pinocchio::nonLinearEffects(model, data, q, v);
    auto c = std::chrono::steady_clock::now();
    sink += data.ddq[0] + data.Minv(0, 0) + data.nle[0];
    t1[k] = std::chrono::duration<double, std::nano>(b - a).count();
    t2[k] = std::chrono::duration<double, std::nano>(c - b).count();
  }
  std::sort(t1.begin(), t1.end());
  std::sort(t2.begin(), t2.end());
  std::printf("nv %d\naba_ns %.1f\nminv_nle_ns %.1f\nsink %g\n", (int)model.nv, t1[N / 2],
              t2[N / 2], sink);
  return 0;
}
