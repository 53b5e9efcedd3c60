#include "colmap_ext/json_util.h"

#include <Eigen/LU>
#include <cmath>
#include <limits>

namespace treemorph::json_util {

Json Parse(const std::string& text, const std::string& path) {
  try {
    return Json::parse(text);
  } catch (const Json::exception& e) {
    throw InputError(path, std::string("malformed JSON: ") + e.what());
  }
}

const Json& Member(const Json& object, const std::string& key,
                   const std::string& path, const std::string& context) {
  if (!object.is_object()) {
    throw InputError(path,
                     (context.empty() ? std::string("top level") : context) +
                         " is not a JSON object");
  }
  const auto it = object.find(key);
  const std::string name = context.empty() ? key : context + "." + key;
  if (it == object.end()) throw InputError(path, "missing field " + name);
  return *it;
}

double Number(const Json& value, const std::string& path,
              const std::string& context) {
  if (!value.is_number()) {
    throw InputError(path, context + " must be a number");
  }
  const double v = value.get<double>();
  if (!std::isfinite(v)) throw InputError(path, context + " is not finite");
  return v;
}

int Integer(const Json& value, const std::string& path,
            const std::string& context) {
  if (value.is_number_integer()) {
    const auto v = value.get<int64_t>();
    if (v < std::numeric_limits<int>::min() ||
        v > std::numeric_limits<int>::max()) {
      throw InputError(path, context + " is out of range");
    }
    return static_cast<int>(v);
  }
  if (value.is_number_float()) {
    const double v = value.get<double>();
    if (std::isfinite(v) && v == std::floor(v) && std::abs(v) < 2e9) {
      return static_cast<int>(v);
    }
  }
  throw InputError(path, context + " must be an integer");
}

std::string String(const Json& value, const std::string& path,
                   const std::string& context) {
  if (!value.is_string()) {
    throw InputError(path, context + " must be a string");
  }
  return value.get<std::string>();
}

Eigen::Vector3d Vector3(const Json& value, const std::string& path,
                        const std::string& context) {
  if (!value.is_array() || value.size() != 3) {
    throw InputError(path, context + " must be an array of 3 numbers");
  }
  Eigen::Vector3d v;
  for (int i = 0; i < 3; ++i) {
    v[i] = Number(value[i], path, context + "[" + std::to_string(i) + "]");
  }
  return v;
}

Eigen::Matrix3d Matrix3(const Json& value, const std::string& path,
                        const std::string& context) {
  if (!value.is_array() || value.size() != 3) {
    throw InputError(path,
                     context + " must be a 3x3 matrix (3 rows of 3 numbers)");
  }
  Eigen::Matrix3d m;
  for (int r = 0; r < 3; ++r) {
    if (!value[r].is_array() || value[r].size() != 3) {
      throw InputError(path,
                       context + " must be a 3x3 matrix (3 rows of 3 numbers)");
    }
    for (int c = 0; c < 3; ++c) {
      m(r, c) = Number(
          value[r][c], path,
          context + "[" + std::to_string(r) + "][" + std::to_string(c) + "]");
    }
  }
  return m;
}

void RequireRotation(const Eigen::Matrix3d& r, double tolerance,
                     const std::string& path, const std::string& context) {
  const double orth =
      (r.transpose() * r - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff();
  const double det = r.determinant();
  if (!(orth <= tolerance) || !(std::abs(det - 1.0) <= tolerance)) {
    throw InputError(path, context +
                               " is not a rotation matrix (orthonormal with "
                               "determinant 1; max |R^T R - I| = " +
                               std::to_string(orth) +
                               ", det = " + std::to_string(det) + ")");
  }
}

Json ToJson(const Eigen::Vector3d& v) {
  return Json::array({v[0], v[1], v[2]});
}

Json ToJson(const Eigen::Matrix3d& m) {
  Json rows = Json::array();
  for (int r = 0; r < 3; ++r) {
    rows.push_back(Json::array({m(r, 0), m(r, 1), m(r, 2)}));
  }
  return rows;
}

}  // namespace treemorph::json_util
