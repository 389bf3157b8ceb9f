#pragma once
// Small vector types shared by the engine. Eigen fixed-size types, unaligned (3 doubles) so they pack
// densely in the structure-of-arrays vectors.
#include <Eigen/Core>
#include <Eigen/Geometry>

namespace dem {
using Vec3 = Eigen::Vector3d;
using Mat3 = Eigen::Matrix3d;
using Quat = Eigen::Quaterniond;
}  // namespace dem
