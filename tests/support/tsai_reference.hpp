// The Tsai camera model exactly as Tsai's own code evaluates it (world in millimetres,
// R = Rz·Ry·Rx, undistortion x_u = x_d (1 + κ1 r_d²) solved for x_d by fixed-point
// iteration), for checking conversions of PETS calibrations against their source.
#pragma once

#include <Eigen/Geometry>

namespace livemap::test {

struct TsaiCalibration {
  double f, kappa1, cx, cy, sx, dpx, dpy;
  Eigen::Vector3d t_mm;
  double rx, ry, rz;
};

// ../shared/data/video/pets2009-s2l1/View_001.xml
inline const TsaiCalibration kPetsView001{5.5549183034, 5.1113043639e-03, 3.2422149053e+02, 2.8256650051e+02,
                                              1.0937855397, 5.1273271277e-03, 4.65e-03,
                                              {8.2873214225e+02, -3.1754796051e+03, 3.5469298547e+04},
                                              2.0405458695, -8.9337703748e-01, -4.3056124791e-01};

inline Eigen::Vector2d tsai_project(const TsaiCalibration& c, const Eigen::Vector3d& p_m) {
  const Eigen::Matrix3d R = (Eigen::AngleAxisd(c.rz, Eigen::Vector3d::UnitZ()) * Eigen::AngleAxisd(c.ry, Eigen::Vector3d::UnitY()) *
                             Eigen::AngleAxisd(c.rx, Eigen::Vector3d::UnitX()))
                                .toRotationMatrix();
  const Eigen::Vector3d pc = R * (p_m * 1000.0) + c.t_mm;
  const double xu = c.f * pc.x() / pc.z(), yu = c.f * pc.y() / pc.z();
  double xd = xu, yd = yu;
  for (int i = 0; i < 50; ++i) {
    const double s = 1 + c.kappa1 * (xd * xd + yd * yd);
    xd = xu / s;
    yd = yu / s;
  }
  return {c.sx * xd / c.dpx + c.cx, yd / c.dpy + c.cy};
}

}  // namespace livemap::test
