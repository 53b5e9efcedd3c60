#include "morphology/ply_io.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <fstream>
#include <map>
#include <sstream>

#include "colmap_ext/atomic_file.h"
#include "colmap_ext/error.h"

namespace treemorph {
namespace {

enum class Type {
  kInt8,
  kUint8,
  kInt16,
  kUint16,
  kInt32,
  kUint32,
  kFloat32,
  kFloat64
};

bool ParseType(const std::string& s, Type* t) {
  static const std::map<std::string, Type> kTypes = {
      {"char", Type::kInt8},      {"int8", Type::kInt8},
      {"uchar", Type::kUint8},    {"uint8", Type::kUint8},
      {"short", Type::kInt16},    {"int16", Type::kInt16},
      {"ushort", Type::kUint16},  {"uint16", Type::kUint16},
      {"int", Type::kInt32},      {"int32", Type::kInt32},
      {"uint", Type::kUint32},    {"uint32", Type::kUint32},
      {"float", Type::kFloat32},  {"float32", Type::kFloat32},
      {"double", Type::kFloat64}, {"float64", Type::kFloat64}};
  auto it = kTypes.find(s);
  if (it == kTypes.end()) return false;
  *t = it->second;
  return true;
}

size_t TypeSize(Type t) {
  switch (t) {
    case Type::kInt8:
    case Type::kUint8:
      return 1;
    case Type::kInt16:
    case Type::kUint16:
      return 2;
    case Type::kInt32:
    case Type::kUint32:
    case Type::kFloat32:
      return 4;
    case Type::kFloat64:
      return 8;
  }
  return 0;
}

double ReadBinary(const char* p, Type t) {
  switch (t) {
    case Type::kInt8: {
      int8_t v;
      std::memcpy(&v, p, 1);
      return v;
    }
    case Type::kUint8: {
      uint8_t v;
      std::memcpy(&v, p, 1);
      return v;
    }
    case Type::kInt16: {
      int16_t v;
      std::memcpy(&v, p, 2);
      return v;
    }
    case Type::kUint16: {
      uint16_t v;
      std::memcpy(&v, p, 2);
      return v;
    }
    case Type::kInt32: {
      int32_t v;
      std::memcpy(&v, p, 4);
      return v;
    }
    case Type::kUint32: {
      uint32_t v;
      std::memcpy(&v, p, 4);
      return v;
    }
    case Type::kFloat32: {
      float v;
      std::memcpy(&v, p, 4);
      return v;
    }
    case Type::kFloat64: {
      double v;
      std::memcpy(&v, p, 8);
      return v;
    }
  }
  return 0;
}

struct Property {
  std::string name;
  Type type = Type::kFloat32;
  bool is_list = false;
  Type count_type = Type::kUint8;
};
struct Element {
  std::string name;
  size_t count = 0;
  std::vector<Property> properties;
};
struct Header {
  bool binary = false;
  std::vector<Element> elements;
  size_t body_offset = 0;
};

Header ParseHeader(const std::string& data, const std::string& path) {
  Header h;
  size_t pos = 0;
  auto next_line = [&](std::string* line) {
    if (pos >= data.size()) return false;
    size_t end = data.find('\n', pos);
    if (end == std::string::npos) end = data.size();
    *line = data.substr(pos, end - pos);
    if (!line->empty() && line->back() == '\r') line->pop_back();
    pos = end + 1;
    return true;
  };
  std::string line;
  RequireInput(next_line(&line) && line == "ply", path,
               "not a PLY file (first line is not 'ply')");
  bool have_format = false, ended = false;
  while (next_line(&line)) {
    std::istringstream in(line);
    std::string word;
    in >> word;
    if (word == "format") {
      std::string fmt;
      in >> fmt;
      if (fmt == "ascii") {
        h.binary = false;
      } else if (fmt == "binary_little_endian") {
        h.binary = true;
      } else {
        throw InputError(path, "unsupported PLY format '" + fmt +
                                   "' (ascii or binary_little_endian)");
      }
      have_format = true;
    } else if (word == "element") {
      Element e;
      long long count = -1;
      in >> e.name >> count;
      RequireInput(!in.fail() && count >= 0, path,
                   "malformed PLY element line '" + line + "'");
      e.count = static_cast<size_t>(count);
      h.elements.push_back(e);
    } else if (word == "property") {
      RequireInput(!h.elements.empty(), path,
                   "PLY property before any element");
      Property p;
      std::string t;
      in >> t;
      if (t == "list") {
        std::string ct, vt;
        in >> ct >> vt >> p.name;
        RequireInput(ParseType(ct, &p.count_type) && ParseType(vt, &p.type),
                     path, "unknown PLY type in '" + line + "'");
        p.is_list = true;
      } else {
        in >> p.name;
        RequireInput(ParseType(t, &p.type), path,
                     "unknown PLY type '" + t + "'");
      }
      RequireInput(!p.name.empty(), path,
                   "malformed PLY property '" + line + "'");
      h.elements.back().properties.push_back(p);
    } else if (word == "end_header") {
      ended = true;
      break;
    } else if (word == "comment" || word == "obj_info" || word.empty()) {
      continue;
    } else {
      throw InputError(path, "unexpected PLY header line '" + line + "'");
    }
  }
  RequireInput(ended, path, "PLY header has no end_header");
  RequireInput(have_format, path, "PLY header has no format line");
  h.body_offset = pos;
  return h;
}

// Reads every element's rows into doubles (lists: count then values).
// Returns rows of the elements up to and including `last_needed`.
// Throws unless `count` rows of at least `min_row_bytes` (at least 1) fit
// in the `remaining` bytes of the body: a header's count never allocates
// more than the file can hold.
void CheckRowCount(const Element& el, size_t min_row_bytes, size_t remaining,
                   const std::string& path) {
  if (el.count > remaining / std::max<size_t>(min_row_bytes, 1)) {
    throw InputError(path, "PLY element '" + el.name + "' declares " +
                               std::to_string(el.count) +
                               " rows but the body has only " +
                               std::to_string(remaining) + " bytes left");
  }
}

// A list length read from the file: a whole number in [0, 1e6).
int ListLength(double count, const Element& el, const std::string& path) {
  RequireInput(count >= 0 && count < 1e6 && count == std::floor(count), path,
               "bad PLY list length in '" + el.name + "'");
  return static_cast<int>(count);
}

std::vector<std::vector<std::vector<double>>> ReadBody(
    const std::string& data, const Header& h, size_t last_needed,
    const std::string& path) {
  std::vector<std::vector<std::vector<double>>> out(last_needed + 1);
  if (h.binary) {
    size_t pos = h.body_offset;
    for (size_t e = 0; e <= last_needed; ++e) {
      const Element& el = h.elements[e];
      size_t min_row_bytes = 0;
      for (const Property& p : el.properties) {
        min_row_bytes += TypeSize(p.is_list ? p.count_type : p.type);
      }
      CheckRowCount(el, min_row_bytes, data.size() - std::min(pos, data.size()),
                    path);
      out[e].resize(el.count);
      for (size_t r = 0; r < el.count; ++r) {
        auto& row = out[e][r];
        for (const Property& p : el.properties) {
          if (p.is_list) {
            const size_t cs = TypeSize(p.count_type);
            RequireInput(pos + cs <= data.size(), path,
                         "PLY body truncated in element '" + el.name + "'");
            const double count = ReadBinary(data.data() + pos, p.count_type);
            pos += cs;
            const int length = ListLength(count, el, path);
            row.push_back(count);
            for (int i = 0; i < length; ++i) {
              RequireInput(pos + TypeSize(p.type) <= data.size(), path,
                           "PLY body truncated in element '" + el.name + "'");
              row.push_back(ReadBinary(data.data() + pos, p.type));
              pos += TypeSize(p.type);
            }
          } else {
            RequireInput(pos + TypeSize(p.type) <= data.size(), path,
                         "PLY body truncated in element '" + el.name + "' (" +
                             std::to_string(r) + " of " +
                             std::to_string(el.count) + " rows)");
            row.push_back(ReadBinary(data.data() + pos, p.type));
            pos += TypeSize(p.type);
          }
        }
      }
    }
  } else {
    std::istringstream in(data.substr(h.body_offset));
    const size_t body_bytes = data.size() - std::min(h.body_offset, data.size());
    for (size_t e = 0; e <= last_needed; ++e) {
      const Element& el = h.elements[e];
      // Every row is a non-blank line: at least 1 byte each.
      CheckRowCount(el, 1, body_bytes, path);
      out[e].resize(el.count);
      for (size_t r = 0; r < el.count; ++r) {
        std::string line;
        do {
          RequireInput(static_cast<bool>(std::getline(in, line)), path,
                       "PLY body truncated in element '" + el.name + "' (" +
                           std::to_string(r) + " of " +
                           std::to_string(el.count) + " rows)");
        } while (line.find_first_not_of(" \t\r") == std::string::npos);
        std::istringstream row_in(line);
        auto& row = out[e][r];
        for (const Property& p : el.properties) {
          double v;
          RequireInput(static_cast<bool>(row_in >> v), path,
                       "malformed PLY row " + std::to_string(r) +
                           " of element '" + el.name + "'");
          row.push_back(v);
          if (p.is_list) {
            const int length = ListLength(v, el, path);
            for (int i = 0; i < length; ++i) {
              double x;
              RequireInput(static_cast<bool>(row_in >> x), path,
                           "malformed PLY list in element '" + el.name + "'");
              row.push_back(x);
            }
          }
        }
      }
    }
  }
  return out;
}

int FindProperty(const Element& e, const std::string& name) {
  for (size_t i = 0; i < e.properties.size(); ++i) {
    if (e.properties[i].name == name) return static_cast<int>(i);
  }
  return -1;
}

template <typename T>
void Put(std::ostream& out, T v) {
  out.write(reinterpret_cast<const char*>(&v), sizeof(T));
}

}  // namespace

PointCloud ReadPointCloudPly(const std::string& path) {
  const std::string data = ReadFileToString(path);
  const Header h = ParseHeader(data, path);
  int vertex = -1;
  for (size_t i = 0; i < h.elements.size(); ++i) {
    if (h.elements[i].name == "vertex") vertex = static_cast<int>(i);
  }
  RequireInput(vertex >= 0, path, "PLY file has no vertex element");
  const Element& el = h.elements[vertex];
  for (const Property& p : el.properties) {
    RequireInput(!p.is_list, path,
                 "list property '" + p.name + "' in the vertex element");
  }
  const int ix = FindProperty(el, "x"), iy = FindProperty(el, "y"),
            iz = FindProperty(el, "z");
  RequireInput(ix >= 0 && iy >= 0 && iz >= 0, path,
               "PLY vertex element lacks x, y or z");
  const int ir = FindProperty(el, "red"), ig = FindProperty(el, "green"),
            ib = FindProperty(el, "blue"), is = FindProperty(el, "side");
  const auto body = ReadBody(data, h, vertex, path);
  PointCloud cloud;
  cloud.positions.reserve(el.count);
  for (size_t r = 0; r < el.count; ++r) {
    const auto& row = body[vertex][r];
    const Eigen::Vector3d p(row[ix], row[iy], row[iz]);
    RequireInput(p.allFinite(), path,
                 "vertex " + std::to_string(r) + " is not finite");
    cloud.positions.push_back(p);
    if (ir >= 0 && ig >= 0 && ib >= 0) {
      for (const int c : {ir, ig, ib}) {
        RequireInput(row[c] >= 0 && row[c] < 256, path,
                     "vertex " + std::to_string(r) +
                         ": colour outside 0-255");
      }
      cloud.colors.push_back({static_cast<uint8_t>(row[ir]),
                              static_cast<uint8_t>(row[ig]),
                              static_cast<uint8_t>(row[ib])});
    }
    if (is >= 0) {
      RequireInput(row[is] > -129 && row[is] < 128, path,
                   "vertex " + std::to_string(r) + ": side outside -128-127");
      cloud.sides.push_back(static_cast<int8_t>(row[is]));
    }
  }
  return cloud;
}

void WritePointCloudPly(const std::string& path, const PointCloud& cloud,
                        const std::vector<int>* labels) {
  const bool colors = cloud.colors.size() == cloud.size() && cloud.size() > 0;
  const bool sides = cloud.sides.size() == cloud.size() && cloud.size() > 0;
  const bool with_labels = labels && labels->size() == cloud.size();
  WriteFileAtomically(path, [&](std::ostream& out) {
    out << "ply\nformat binary_little_endian 1.0\n"
        << "comment treemorph merged point cloud (metres, merged frame)\n"
        << "element vertex " << cloud.size() << "\n"
        << "property float x\nproperty float y\nproperty float z\n";
    if (colors)
      out << "property uchar red\nproperty uchar green\nproperty uchar blue\n";
    if (sides) out << "property char side\n";
    if (with_labels) out << "property int tree\n";
    out << "end_header\n";
    for (size_t i = 0; i < cloud.size(); ++i) {
      for (int k = 0; k < 3; ++k)
        Put<float>(out, static_cast<float>(cloud.positions[i][k]));
      if (colors)
        for (int k = 0; k < 3; ++k) Put<uint8_t>(out, cloud.colors[i][k]);
      if (sides) Put<int8_t>(out, cloud.sides[i]);
      if (with_labels) Put<int32_t>(out, (*labels)[i]);
    }
  });
}

void WriteMeshPly(const std::string& path, const TriangleMesh& mesh) {
  WriteFileAtomically(path, [&](std::ostream& out) {
    out << "ply\nformat binary_little_endian 1.0\n"
        << "comment treemorph canopy mesh (metres, merged frame, outward "
           "counter-clockwise triangles)\n"
        << "element vertex " << mesh.vertices.size() << "\n"
        << "property float x\nproperty float y\nproperty float z\n"
        << "element face " << mesh.triangles.size() << "\n"
        << "property list uchar int vertex_indices\nend_header\n";
    for (const Eigen::Vector3d& v : mesh.vertices) {
      for (int k = 0; k < 3; ++k) Put<float>(out, static_cast<float>(v[k]));
    }
    for (const Eigen::Vector3i& t : mesh.triangles) {
      Put<uint8_t>(out, 3);
      for (int k = 0; k < 3; ++k) Put<int32_t>(out, t[k]);
    }
  });
}

TriangleMesh ReadMeshPly(const std::string& path) {
  const std::string data = ReadFileToString(path);
  const Header h = ParseHeader(data, path);
  int vertex = -1, face = -1;
  for (size_t i = 0; i < h.elements.size(); ++i) {
    if (h.elements[i].name == "vertex") vertex = static_cast<int>(i);
    if (h.elements[i].name == "face") face = static_cast<int>(i);
  }
  RequireInput(vertex >= 0 && face >= 0, path,
               "PLY mesh needs a vertex and a face element");
  const auto body = ReadBody(data, h, std::max(vertex, face), path);
  const Element& ve = h.elements[vertex];
  const int ix = FindProperty(ve, "x"), iy = FindProperty(ve, "y"),
            iz = FindProperty(ve, "z");
  RequireInput(ix >= 0 && iy >= 0 && iz >= 0, path,
               "PLY vertex element lacks x, y or z");
  TriangleMesh mesh;
  for (const auto& row : body[vertex])
    mesh.vertices.emplace_back(row[ix], row[iy], row[iz]);
  const Element& fe = h.elements[face];
  RequireInput(!fe.properties.empty() && fe.properties[0].is_list, path,
               "PLY face element does not start with a list property");
  for (const auto& row : body[face]) {
    RequireInput(!row.empty() && row[0] == 3 && row.size() >= 4, path,
                 "PLY face is not a triangle");
    // Indices are checked as doubles, before any conversion.
    for (int k = 1; k <= 3; ++k) {
      RequireInput(row[k] >= 0 &&
                       row[k] < static_cast<double>(mesh.vertices.size()) &&
                       row[k] == std::floor(row[k]),
                   path, "PLY face index out of range");
    }
    Eigen::Vector3i t(static_cast<int>(row[1]), static_cast<int>(row[2]),
                      static_cast<int>(row[3]));
    mesh.triangles.push_back(t);
  }
  return mesh;
}

}  // namespace treemorph
