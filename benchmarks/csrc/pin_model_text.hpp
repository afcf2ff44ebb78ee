// The model text of benchmarks/robots.py (pinocchio_text): one line per joint from the base,
//   TYPE ax ay az  R00 R01 R02 R10 R11 R12 R20 R21 R22  px py pz  mass cx cy cz  Ixx Ixy Ixz Iyy Iyz Izz  armature  gx gy gz
// TYPE: RX RY RZ RU PX PY PZ PU (U: unaligned, along (ax, ay, az)); g: gravity (first line).
// Read into a pinocchio::Model by the C++ peers (pin_chain_peer.cpp, pin_codegen_peer.cpp).
#pragma once
#include <pinocchio/multibody.hpp>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

using pinocchio::JointIndex;

inline JointIndex add_joint(pinocchio::Model &model, JointIndex parent, const std::string &type,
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

inline pinocchio::Model read_model_text(const char *path) {
  std::ifstream in(path);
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
    parent = add_joint(model, parent, type, axis, place, k);
    model.appendBodyToJoint(parent, pinocchio::Inertia(v[15], Eigen::Vector3d(v[16], v[17], v[18]), I));
    armature.push_back(v[25]);
    if (k == 0) model.gravity.linear(Eigen::Vector3d(v[26], v[27], v[28]));
  }
  for (int i = 0; i < model.nv; i++) model.armature[i] = armature[i];
  return model;
}
