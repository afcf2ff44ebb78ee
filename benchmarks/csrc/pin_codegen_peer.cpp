// Pinocchio with its code generation (CppADCodeGen) as the peer of a robot file: the model of
// pin_chain_peer.cpp (the same text, read by the same reader), cast to CppAD's code-generation
// scalar, taped through pinocchio::aba, rnea and computeMinverse, emitted as C by CppADCodeGen
// and compiled by it into shared libraries in the working directory (kept: a second run with
// the same libraries only tapes and loads them). Each generated function is then timed per
// call through the generated model's ForwardZero, as Pinocchio's own codegen benchmarks call it.
// Usage: pin_codegen_peer N MODEL.txt CC CFLAGS (CC an absolute path: CppADCodeGen execs it
// without a PATH search). Prints "nv <n>", "cg_aba_ns <median>",
// "cg_rnea_ns <median>", "cg_minv_ns <median>" and the values at one point for a check.
#include <pinocchio/codegen/cppadcg-algo.hpp>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <vector>

#include "pin_model_text.hpp"

using Model = pinocchio::Model;

// The generated forward function only: the Jacobians CodeGenBase also builds by default would
// multiply the generated code (and its compile time) for nothing timed here.
template <class Gen>
struct ForwardOnly : Gen {
  explicit ForwardOnly(const Model &model) : Gen(model) { this->build_jacobian = false; }
  const Eigen::VectorXd &out() const { return this->y; }
};

template <class Gen, class Eval>
static double time_median(Gen &gen, long N, Eval eval) {
  std::vector<double> t(N);
  for (long k = 0; k < N; k++) {
    auto a = std::chrono::steady_clock::now();
    eval(gen, k);
    auto b = std::chrono::steady_clock::now();
    t[k] = std::chrono::duration<double, std::nano>(b - a).count();
  }
  std::sort(t.begin(), t.end());
  return t[N / 2];
}

int main(int argc, char **argv) {
  if (argc != 5) {
    std::fprintf(stderr, "usage: %s N MODEL.txt CC CFLAGS\n", argv[0]);
    return 2;
  }
  const long N = std::atol(argv[1]);
  const std::string cc = argv[3], flags = argv[4];
  Model model = read_model_text(argv[2]);
  model.name = "peer";
  const int nv = model.nv;
  Eigen::VectorXd q(nv), v(nv), u(nv);
  for (int i = 0; i < nv; i++) { q[i] = 0.1 + 0.05 * i; v[i] = 0.2 - 0.1 * i; u[i] = 1.0; }

  ForwardOnly<pinocchio::CodeGenABA<double>> aba(model);
  ForwardOnly<pinocchio::CodeGenRNEA<double>> rnea(model);
  ForwardOnly<pinocchio::CodeGenMinv<double>> minv(model);
  aba.initLib();
  rnea.initLib();
  minv.initLib();
  aba.loadLib(true, cc, flags);
  rnea.loadLib(true, cc, flags);
  minv.loadLib(true, cc, flags);

  double sink = 0;
  const double t_aba = time_median(aba, N, [&](auto &g, long k) {
    q[0] = 0.1 + 1e-6 * k;
    g.evalFunction(q, v, u);
    sink += g.out()[0];
  });
  const double t_rnea = time_median(rnea, N, [&](auto &g, long k) {
    q[0] = 0.1 + 1e-6 * k;
    g.evalFunction(q, v, u);
    sink += g.out()[0];
  });
  const double t_minv = time_median(minv, N, [&](auto &g, long k) {
    q[0] = 0.1 + 1e-6 * k;
    g.evalFunction(q);
    sink += g.Minv(0, 0);
  });
  // the values at one point, for the caller's check against its own kernels
  q[0] = 0.1;
  aba.evalFunction(q, v, u);
  rnea.evalFunction(q, v, u);
  std::printf("nv %d\ncg_aba_ns %.1f\ncg_rnea_ns %.1f\ncg_minv_ns %.1f\nsink %g\n", nv, t_aba,
              t_rnea, t_minv, sink);
  for (int i = 0; i < nv; i++) std::printf("aba_%d %.17g\nrnea_%d %.17g\n", i, aba.out()[i], i,
                                           rnea.out()[i]);
  return 0;
}
