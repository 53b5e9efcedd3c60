#pragma once

// Small helpers for reading the toolkit's JSON files with nlohmann_json:
// every accessor throws InputError(path, "<context>: <problem>") instead of
// nlohmann's own exceptions, so a malformed file always names itself and the
// offending field. Internal to colmap_ext's readers (rig, LabelMe, ground
// truth).

#include <Eigen/Core>
#include <nlohmann/json.hpp>
#include <string>

#include "colmap_ext/error.h"

namespace treemorph::json_util {

using Json = nlohmann::ordered_json;

// Parses JSON text; malformed text -> InputError(path, "malformed JSON: ...").
Json Parse(const std::string& text, const std::string& path);

// `context` names the field for messages, e.g. "color.width".
const Json& Member(const Json& object, const std::string& key,
                   const std::string& path, const std::string& context);
double Number(const Json& value, const std::string& path,
              const std::string& context);  // finite number
int Integer(const Json& value, const std::string& path,
            const std::string& context);
std::string String(const Json& value, const std::string& path,
                   const std::string& context);
Eigen::Vector3d Vector3(const Json& value, const std::string& path,
                        const std::string& context);
// A 3x3 matrix as an array of 3 rows of 3 numbers.
Eigen::Matrix3d Matrix3(const Json& value, const std::string& path,
                        const std::string& context);
// Throws unless r is orthonormal with det +1 (both within `tolerance`).
void RequireRotation(const Eigen::Matrix3d& r, double tolerance,
                     const std::string& path, const std::string& context);

Json ToJson(const Eigen::Vector3d& v);
Json ToJson(const Eigen::Matrix3d& m);

}  // namespace treemorph::json_util
