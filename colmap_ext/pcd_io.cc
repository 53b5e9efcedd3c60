#include "colmap_ext/pcd_io.h"

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <map>
#include <set>
#include <sstream>
#include <stdexcept>

#include "colmap_ext/atomic_file.h"
#include "colmap_ext/csv_util.h"
#include "colmap_ext/error.h"
#include "colmap_ext/labelme.h"

namespace treemorph {
namespace fs = std::filesystem;

namespace {

struct PcdField {
  std::string name;
  int size = 4;
  char type = 'F';
  int count = 1;
  size_t offset = 0;  // byte offset within a point record
};

struct PcdHeader {
  std::vector<PcdField> fields;
  long long width = -1, height = -1, points = -1;
  std::string data;
  size_t point_bytes = 0;
  size_t data_offset = 0;  // byte offset of the data in the file
};

// Bounds of the header's numbers: WIDTH, HEIGHT and POINTS at most 2^31
// (their products stay far from overflowing), a field's SIZE or COUNT at
// most 2^20.
constexpr long long kMaxHeaderCount = 1LL << 31;
constexpr long long kMaxFieldCount = 1LL << 20;

std::vector<std::string> Tokens(const std::string& line) {
  std::istringstream in(line);
  std::vector<std::string> out;
  std::string t;
  while (in >> t) out.push_back(t);
  return out;
}

// A header count in [0, max]: larger values (or ones strtoll cannot hold)
// are refused here, so that no product of counts overflows later.
long long ParseCount(const std::string& s, const std::string& path,
                     const std::string& key,
                     long long max = kMaxHeaderCount) {
  char* end = nullptr;
  errno = 0;
  const long long v = std::strtoll(s.c_str(), &end, 10);
  if (s.empty() || *end != '\0' || v < 0 || errno == ERANGE) {
    throw InputError(path, "malformed PCD header: " + key + " \"" + s + "\"");
  }
  if (v > max) {
    throw InputError(path, "malformed PCD header: " + key + " " + s +
                               " is larger than " + std::to_string(max));
  }
  return v;
}

PcdHeader ParseHeader(const std::string& bytes, const std::string& path) {
  PcdHeader h;
  std::vector<int> sizes, counts;
  std::vector<char> types;
  size_t pos = 0;
  while (true) {
    if (pos >= bytes.size()) {
      throw InputError(path, "malformed PCD header: no DATA line");
    }
    size_t eol = bytes.find('\n', pos);
    if (eol == std::string::npos) eol = bytes.size();
    const std::string line = bytes.substr(pos, eol - pos);
    pos = std::min(eol + 1, bytes.size());
    const auto tok = Tokens(line);
    if (tok.empty() || tok[0][0] == '#') continue;
    const std::string& key = tok[0];
    if (key == "VERSION" || key == "VIEWPOINT") continue;
    if (key == "FIELDS" || key == "COLUMNS") {
      for (size_t i = 1; i < tok.size(); ++i) {
        h.fields.push_back(PcdField{tok[i]});
      }
    } else if (key == "SIZE") {
      for (size_t i = 1; i < tok.size(); ++i) {
        sizes.push_back(
            static_cast<int>(ParseCount(tok[i], path, "SIZE", kMaxFieldCount)));
      }
    } else if (key == "TYPE") {
      for (size_t i = 1; i < tok.size(); ++i) {
        if (tok[i].size() != 1 ||
            std::string("FIU").find(tok[i][0]) == std::string::npos) {
          throw InputError(path, "malformed PCD header: TYPE \"" + tok[i] +
                                     "\" (expected F, I or U)");
        }
        types.push_back(tok[i][0]);
      }
    } else if (key == "COUNT") {
      for (size_t i = 1; i < tok.size(); ++i) {
        counts.push_back(static_cast<int>(
            ParseCount(tok[i], path, "COUNT", kMaxFieldCount)));
      }
    } else if (key == "WIDTH" && tok.size() == 2) {
      h.width = ParseCount(tok[1], path, "WIDTH");
    } else if (key == "HEIGHT" && tok.size() == 2) {
      h.height = ParseCount(tok[1], path, "HEIGHT");
    } else if (key == "POINTS" && tok.size() == 2) {
      h.points = ParseCount(tok[1], path, "POINTS");
    } else if (key == "DATA" && tok.size() == 2) {
      h.data = tok[1];
      h.data_offset = pos;
      break;
    } else {
      throw InputError(path, "malformed PCD header line \"" + line + "\"");
    }
  }
  const size_t n = h.fields.size();
  if (n == 0) throw InputError(path, "malformed PCD header: no FIELDS");
  if (sizes.size() != n || types.size() != n) {
    throw InputError(path,
                     "malformed PCD header: FIELDS, SIZE and TYPE "
                     "must have the same number of entries");
  }
  if (counts.empty()) counts.assign(n, 1);
  if (counts.size() != n) {
    throw InputError(path,
                     "malformed PCD header: COUNT must have one entry "
                     "per field");
  }
  for (size_t i = 0; i < n; ++i) {
    h.fields[i].size = sizes[i];
    h.fields[i].type = types[i];
    h.fields[i].count = counts[i];
    h.fields[i].offset = h.point_bytes;
    if (sizes[i] != 1 && sizes[i] != 2 && sizes[i] != 4 && sizes[i] != 8) {
      throw InputError(path, "malformed PCD header: SIZE " +
                                 std::to_string(sizes[i]) + " of field " +
                                 h.fields[i].name);
    }
    h.point_bytes += static_cast<size_t>(sizes[i]) * counts[i];
  }
  if (h.width < 0) throw InputError(path, "malformed PCD header: no WIDTH");
  if (h.height < 0) h.height = 1;
  if (h.points < 0) h.points = h.width * h.height;
  if (h.points != h.width * h.height) {
    throw InputError(path, "malformed PCD header: POINTS " +
                               std::to_string(h.points) + " != WIDTH * HEIGHT");
  }
  for (const char* axis : {"x", "y", "z"}) {
    bool ok = false;
    for (const auto& f : h.fields) {
      if (f.name == axis) {
        ok = f.type == 'F' && (f.size == 4 || f.size == 8) && f.count == 1;
        if (!ok) {
          throw InputError(path, std::string("PCD field ") + axis +
                                     " must be a float32 or float64 scalar");
        }
      }
    }
    if (!ok) throw InputError(path, std::string("PCD has no field ") + axis);
  }
  return h;
}

const PcdField& FieldOf(const PcdHeader& h, const std::string& name) {
  for (const auto& f : h.fields) {
    if (f.name == name) return f;
  }
  throw std::logic_error("missing field");  // ParseHeader checked
}

double ReadFloat(const unsigned char* p, int size) {
  if (size == 4) {
    float v;
    std::memcpy(&v, p, 4);
    return v;
  }
  double v;
  std::memcpy(&v, p, 8);
  return v;
}

void AddPoint(const Eigen::Vector3d& p, PcdCloud* cloud) {
  if (p.allFinite()) {
    cloud->points.push_back(p);
  } else {
    ++cloud->num_non_finite;
  }
}

uint32_t LittleEndian32(const unsigned char* p) {
  return uint32_t(p[0]) | (uint32_t(p[1]) << 8) | (uint32_t(p[2]) << 16) |
         (uint32_t(p[3]) << 24);
}

}  // namespace

std::vector<unsigned char> LzfDecompress(const unsigned char* data, size_t size,
                                         size_t expected_size) {
  std::vector<unsigned char> out;
  out.reserve(expected_size);
  size_t i = 0;
  while (i < size) {
    const unsigned ctrl = data[i++];
    if (ctrl < 32) {  // literal run of ctrl + 1 bytes
      const size_t len = ctrl + 1;
      if (i + len > size) throw std::runtime_error("LZF literal past the end");
      out.insert(out.end(), data + i, data + i + len);
      i += len;
    } else {  // back reference
      size_t len = ctrl >> 5;
      if (len == 7) {
        if (i >= size) throw std::runtime_error("LZF truncated");
        len += data[i++];
      }
      if (i >= size) throw std::runtime_error("LZF truncated");
      const size_t back = ((ctrl & 0x1f) << 8) + data[i++] + 1;
      if (back > out.size()) throw std::runtime_error("LZF bad reference");
      size_t ref = out.size() - back;
      for (size_t k = 0; k < len + 2; ++k) out.push_back(out[ref++]);
    }
    if (out.size() > expected_size) {
      throw std::runtime_error("LZF output larger than expected");
    }
  }
  if (out.size() != expected_size) {
    throw std::runtime_error("LZF output size " + std::to_string(out.size()) +
                             " != " + std::to_string(expected_size));
  }
  return out;
}

PcdCloud ReadPcd(const std::string& path) {
  if (!fs::is_regular_file(path)) {
    throw InputError(path, "file does not exist");
  }
  const std::string bytes = ReadFileToString(path);
  const PcdHeader h = ParseHeader(bytes, path);
  const PcdField& fx = FieldOf(h, "x");
  const PcdField& fy = FieldOf(h, "y");
  const PcdField& fz = FieldOf(h, "z");
  const size_t n = static_cast<size_t>(h.points);
  PcdCloud cloud;
  const auto* data =
      reinterpret_cast<const unsigned char*>(bytes.data()) + h.data_offset;
  const size_t available = bytes.size() - h.data_offset;
  // Memory follows the file, not the header: no more points are reserved
  // than the data could hold (an ASCII point takes at least 2 bytes).
  cloud.points.reserve(std::min(n, available / 2));
  if (h.data == "binary") {
    if (h.point_bytes == 0 || n > available / h.point_bytes) {
      throw InputError(
          path, "truncated binary PCD data: " + std::to_string(available) +
                    " bytes for " + std::to_string(n) + " points of " +
                    std::to_string(h.point_bytes) + " bytes");
    }
    for (size_t i = 0; i < n; ++i) {
      const unsigned char* p = data + i * h.point_bytes;
      AddPoint(
          {ReadFloat(p + fx.offset, fx.size), ReadFloat(p + fy.offset, fy.size),
           ReadFloat(p + fz.offset, fz.size)},
          &cloud);
    }
  } else if (h.data == "binary_compressed") {
    if (available < 8) throw InputError(path, "truncated compressed PCD data");
    const uint32_t compressed = LittleEndian32(data);
    const uint32_t uncompressed = LittleEndian32(data + 4);
    // LZF expands at most 264 bytes out of a 3-byte back reference, so
    // an uncompressed size beyond 88 x the compressed one is a lie (and
    // would be allocated up front).
    if (uncompressed != n * h.point_bytes || available - 8 < compressed ||
        uncompressed > 88 * static_cast<uint64_t>(compressed)) {
      throw InputError(path, "inconsistent binary_compressed PCD sizes");
    }
    std::vector<unsigned char> raw;
    try {
      raw = LzfDecompress(data + 8, compressed, uncompressed);
    } catch (const std::runtime_error& e) {
      throw InputError(
          path, std::string("corrupt binary_compressed data: ") + e.what());
    }
    // Field-major layout: all values of field 0, then field 1, ...
    auto column = [&](const PcdField& f) { return raw.data() + f.offset * n; };
    const unsigned char *cx = column(fx), *cy = column(fy), *cz = column(fz);
    for (size_t i = 0; i < n; ++i) {
      AddPoint({ReadFloat(cx + i * fx.size, fx.size),
                ReadFloat(cy + i * fy.size, fy.size),
                ReadFloat(cz + i * fz.size, fz.size)},
               &cloud);
    }
  } else if (h.data == "ascii") {
    // Column index of each field's first value.
    std::vector<size_t> column(h.fields.size());
    size_t num_columns = 0;
    for (size_t i = 0; i < h.fields.size(); ++i) {
      column[i] = num_columns;
      num_columns += h.fields[i].count;
    }
    auto col_of = [&](const PcdField& f) { return column[&f - &h.fields[0]]; };
    const size_t ix = col_of(fx), iy = col_of(fy), iz = col_of(fz);
    std::istringstream in(bytes.substr(h.data_offset));
    std::string line;
    size_t read = 0;
    while (read < n && std::getline(in, line)) {
      const auto tok = Tokens(line);
      if (tok.empty()) continue;
      if (tok.size() != num_columns) {
        throw InputError(path, "ASCII PCD point " + std::to_string(read) +
                                   " has " + std::to_string(tok.size()) +
                                   " values, expected " +
                                   std::to_string(num_columns));
      }
      auto value = [&](size_t i, int size) {
        const std::string& s = tok[i];
        char* end = nullptr;
        // A float32 field holds the nearest float to the decimal text.
        const double v = size == 4 ? std::strtof(s.c_str(), &end)
                                   : std::strtod(s.c_str(), &end);
        if (*end != '\0') {
          throw InputError(path, "ASCII PCD point " + std::to_string(read) +
                                     ": \"" + s + "\" is not a number");
        }
        return v;
      };
      AddPoint({value(ix, fx.size), value(iy, fy.size), value(iz, fz.size)},
               &cloud);
      ++read;
    }
    if (read < n) {
      throw InputError(
          path, "truncated ASCII PCD data: " + std::to_string(read) + " of " +
                    std::to_string(n) + " points");
    }
  } else {
    throw InputError(path, "unknown PCD DATA \"" + h.data +
                               "\" (expected ascii, binary or "
                               "binary_compressed)");
  }
  return cloud;
}

void WritePcd(const std::string& path,
              const std::vector<Eigen::Vector3d>& points,
              PcdDataFormat format) {
  const size_t n = points.size();
  std::ostringstream out;
  out << "# .PCD v0.7 - Point Cloud Data file format\nVERSION 0.7\n"
      << "FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH " << n
      << "\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS " << n << "\nDATA "
      << (format == PcdDataFormat::kAscii    ? "ascii"
          : format == PcdDataFormat::kBinary ? "binary"
                                             : "binary_compressed")
      << "\n";
  std::string body;
  if (format == PcdDataFormat::kAscii) {
    std::ostringstream a;
    a.precision(9);  // float32 round trip
    for (const auto& p : points) {
      a << static_cast<float>(p.x()) << " " << static_cast<float>(p.y()) << " "
        << static_cast<float>(p.z()) << "\n";
    }
    body = a.str();
  } else {
    std::vector<float> values;
    values.reserve(3 * n);
    if (format == PcdDataFormat::kBinary) {
      for (const auto& p : points) {
        for (int k = 0; k < 3; ++k) values.push_back(static_cast<float>(p[k]));
      }
    } else {
      for (int k = 0; k < 3; ++k) {
        for (const auto& p : points) values.push_back(static_cast<float>(p[k]));
      }
    }
    const std::string raw(reinterpret_cast<const char*>(values.data()),
                          values.size() * sizeof(float));
    if (format == PcdDataFormat::kBinary) {
      body = raw;
    } else {
      std::string lzf;
      for (size_t i = 0; i < raw.size(); i += 32) {
        const size_t len = std::min<size_t>(32, raw.size() - i);
        lzf += static_cast<char>(len - 1);
        lzf += raw.substr(i, len);
      }
      auto le32 = [](uint32_t v) {
        std::string s(4, '\0');
        for (int k = 0; k < 4; ++k)
          s[k] = static_cast<char>((v >> (8 * k)) & 0xff);
        return s;
      };
      body = le32(static_cast<uint32_t>(lzf.size())) +
             le32(static_cast<uint32_t>(raw.size())) + lzf;
    }
  }
  WriteStringAtomically(path, out.str() + body);
}

std::vector<LidarSlice> LoadLidarSlices(const std::string& dir_in) {
  const fs::path dir = fs::absolute(dir_in).lexically_normal();
  if (!fs::is_directory(dir)) {
    throw InputError(dir.string(), "folder does not exist");
  }
  const std::string gt_path = (dir / "ground_truth.csv").string();
  if (!fs::is_regular_file(gt_path)) {
    throw InputError(gt_path, "file does not exist");
  }
  std::vector<std::string> stems;
  for (const auto& e : fs::directory_iterator(dir)) {
    if (e.is_regular_file() && e.path().extension() == ".pcd") {
      stems.push_back(e.path().stem().string());
    }
  }
  const auto rows = csv_util::ParseCsv(ReadFileToString(gt_path), gt_path);
  if (rows.empty()) throw InputError(gt_path, "empty file");
  const int i_tree = csv_util::ColumnIndex(rows[0], "tree_id");
  const int i_dbh = csv_util::ColumnIndex(rows[0], "dbh_m");
  if (i_tree < 0 || i_dbh < 0) {
    throw InputError(gt_path,
                     "line 1: header must name the columns tree_id "
                     "and dbh_m");
  }
  std::vector<LidarSlice> out;
  std::set<std::string> ids;
  for (size_t r = 1; r < rows.size(); ++r) {
    const auto& row = rows[r];
    const std::string where = "line " + std::to_string(row.line);
    if (row.fields.size() <= static_cast<size_t>(std::max(i_tree, i_dbh))) {
      throw InputError(gt_path, where + ": too few fields");
    }
    LidarSlice slice;
    slice.line = row.line;
    slice.tree_id = row.fields[i_tree];
    if (!IsValidTreeId(slice.tree_id)) {
      throw InputError(gt_path,
                       where + ": invalid tree id \"" + slice.tree_id + "\"");
    }
    if (!ids.insert(slice.tree_id).second) {
      throw InputError(
          gt_path, where + ": tree \"" + slice.tree_id + "\" is listed twice");
    }
    slice.dbh_m =
        csv_util::ParseNumber(row.fields[i_dbh], gt_path, row.line, "dbh_m");
    if (!(slice.dbh_m > 0)) {
      throw InputError(gt_path, where + ": dbh_m must be positive");
    }
    std::vector<std::string> matches;
    const std::string prefix = "tree_" + slice.tree_id;
    for (const auto& s : stems) {
      if (s == slice.tree_id || s == prefix ||
          s.compare(0, prefix.size() + 1, prefix + "_") == 0) {
        matches.push_back(s);
      }
    }
    if (matches.empty()) {
      throw InputError(gt_path, where + ": no PCD for tree \"" + slice.tree_id +
                                    "\" in " + dir.string());
    }
    if (matches.size() > 1) {
      throw InputError(gt_path, where + ": tree \"" + slice.tree_id +
                                    "\" matches " + matches[0] + ".pcd and " +
                                    matches[1] + ".pcd");
    }
    slice.pcd_path = (dir / (matches[0] + ".pcd")).string();
    out.push_back(std::move(slice));
  }
  return out;
}

}  // namespace treemorph
