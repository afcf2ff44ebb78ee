// The compiled Pinocchio peer of a robot file. Pinocchio's Python URDF parser builds the model
// (benchmarks/robots.py); its joints, placements and inertias come here as text, exactly as
// Pinocchio chose them (RX/RY/RZ for axis-aligned revolute joints, RevoluteUnaligned otherwise,
// prismatic likewise), and aba and computeMinverse + nonLinearEffects are timed per sample.
// Usage: pin_chain_peer N MODEL.txt. Each line of MODEL.txt, one per joint from the base:
//   TYPE ax ay az  R00 R01 R02 R10 R11 R12 R20 R21 R22  px py pz  mass cx cy cz  Ixx Ixy Ixz Iyy Iyz Izz  armature  gx gy gz
// TYPE: RX RY RZ RU PX PY PZ PU (U: unaligned, along (ax, ay, az)); g: gravity (first line).
// Prints: "nv <n>", "aba_ns <median>", "minv_nle_ns <median>".
#include <pinocchio/multibody.hpp>
#include <pinocchio/algorithm/aba.hpp>
#include <pinocchio/algorithm/rnea.hpp>
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

using pinocchio::JointIndex;

static JointIndex add(pinocchio::Model &model, JointIndex parent, const std::string &type,
                      const Eigen::Vector3d &axis, const pinocchio::SE3 &place, int k) {
  const std::string name = "j" + std::to_string(k);
  if (type == "RX") return model.addJoint(parent, pinocchio::JointModelRX(), place, name);
  if (type == "RY") return model.addJoint(parent, pinocchio::JointModelRY(), place, name);
  if (type == "RZ") return model.addJoint(parent, pinocchio::JointModelRZ(), place, name);
  if (type == "RU")
    return model.addJoint(parent, pinocchio::JointModelRevoluteUnaligned(axis), place, name);
  if (type == "PX") return model.addJoint(parent, pinocchio::JointModelPX(), place, name);
  if (type == "PY") return model.addJoint(parent, pinocchio::JointModelPY(), place, name);
  if (type == "PZ") return model.addJoint(parent, pinocchio::JointModelPZ(), place, name);
  return model.addJoint(parent, pinocchio::JointModelPrismaticUnaligned(axis), place, name);
}

int main(int argc, char **argv) {
  if (argc != 3) {
    std::fprintf(stderr, "usage: %s N MODEL.txt\n", argv[0]);
    return 2;
  }
  const long N = std::atol(argv[1]);
  std::ifstream in(argv[2]);
  pinocchio::Model model;
  std::string line;
  JointIndex parent = 0;
  std::vector<double> armature;
  for (int k = 0; std::getline(in, line); k++) {
    std::istringstream s(line);
    std::string type;
    double v[29];
    s >> type;
    for (double &x : v) s >> x;
    Eigen::Vector3d axis(v[0], v[1], v[2]);
    Eigen::Matrix3d R;
    R << v[3], v[4], v[5], v[6], v[7], v[8], v[9], v[10], v[11];
    pinocchio::SE3 place(R, Eigen::Vector3d(v[12], v[13], v[14]));
    Eigen::Matrix3d I;
    I << v[19], v[20], v[21], v[20], v[22], v[23], v[21], v[23], v[24];
    parent = add(model, parent, type, axis, place, k);
    model.appendBodyToJoint(parent, pinocchio::Inertia(v[15], Eigen::Vector3d(v[16], v[17], v[18]), I));
    armature.push_back(v[25]);
    if (k == 0) model.gravity.linear(Eigen::Vector3d(v[26], v[27], v[28]));
  }
  for (int i = 0; i < model.nv; i++) model.armature[i] = armature[i];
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
