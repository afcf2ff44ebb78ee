// The compiled Pinocchio peer: a planar m-link arm (rotors folded into the links, k_r = 1) built
// from the flattened parameters, timing computeMinverse + nonLinearEffects and aba per sample.
// Usage: pin_peer N m a1 l1 m_l1 I_l1 m_m1 I_m1 k_r1 ... g0 f_s f_d
// Prints: "minv_nle_ns <median>" and "aba_ns <median>", then Minv and nle at the first state.
#include <pinocchio/multibody.hpp>
#include <pinocchio/algorithm/aba.hpp>
#include <pinocchio/algorithm/rnea.hpp>
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <vector>

int main(int argc, char **argv) {
  const long N = std::atol(argv[1]);
  const int m = std::atoi(argv[2]);
  std::vector<double> p;
  for (int i = 3; i < argc; i++) p.push_back(std::atof(argv[i]));
  pinocchio::Model model;
  model.gravity.linear(Eigen::Vector3d(0.0, -p[7 * m], 0.0));
  int parent = 0;
  double offset = 0.0;
  for (int i = 0; i < m; i++) {
    const double *L = &p[7 * i];  // a, l, m_l, I_l, m_m, I_m, k_r
    pinocchio::SE3 place(Eigen::Matrix3d::Identity(), Eigen::Vector3d(offset, 0, 0));
    int jid = model.addJoint(parent, pinocchio::JointModelRZ(), place, "j" + std::to_string(i));
    model.appendBodyToJoint(jid, pinocchio::Inertia(L[2], Eigen::Vector3d(L[1], 0, 0),
                                                    Eigen::Matrix3d::Identity() * L[3]));
    model.appendBodyToJoint(jid, pinocchio::Inertia(L[4], Eigen::Vector3d::Zero(),
                                                    Eigen::Matrix3d::Identity() * L[5]));
    parent = jid;
    offset = L[0];
  }
  pinocchio::Data data(model);
  Eigen::VectorXd q(m), v(m), tau(m);
  std::vector<double> t1(N), t2(N);
  double sink = 0;
  for (long k = 0; k < N; k++) {
    for (int i = 0; i < m; i++) { q[i] = 0.1 * i + 1e-6 * k; v[i] = 0.2 - 0.1 * i; tau[i] = 1.0; }
    auto a = std::chrono::steady_clock::now();
    pinocchio::computeMinverse(model, data, q);
    pinocchio::nonLinearEffects(model, data, q, v);
    auto b = std::chrono::steady_clock::now();
    pinocchio::aba(model, data, q, v, tau);
    auto c = std::chrono::steady_clock::now();
    sink += data.Minv(0, 0) + data.nle[0] + data.ddq[0];
    t1[k] = std::chrono::duration<double, std::nano>(b - a).count();
    t2[k] = std::chrono::duration<double, std::nano>(c - b).count();
  }
  std::sort(t1.begin(), t1.end());
  std::sort(t2.begin(), t2.end());
  std::printf("minv_nle_ns %.1f\naba_ns %.1f\nsink %g\n", t1[N / 2], t2[N / 2], sink);
  return 0;
}
