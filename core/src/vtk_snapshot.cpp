#include "dem/vtk_snapshot.hpp"

#include <cstdint>
#include <cstdio>
#include <cstring>
#include <limits>
#include <stdexcept>

#include "dem/contact_law.hpp"
#include "dem/xml_text.hpp"
#include "validate.hpp"

namespace dem {

namespace {

// Raw little-endian values of one DataArray, written byte by byte so that the text does not depend
// on the host's byte order.
class RawArray {
 public:
  void f64(double v) {
    std::uint64_t u;
    std::memcpy(&u, &v, sizeof u);
    put(u, 8);
  }
  void vec(const Vec3& v) {
    for (int a = 0; a < 3; ++a) f64(v[a]);
  }
  void i32(std::int32_t v) { put(static_cast<std::uint32_t>(v), 4); }
  void i64(std::int64_t v) { put(static_cast<std::uint64_t>(v), 8); }
  const std::string& bytes() const { return bytes_; }

 private:
  void put(std::uint64_t u, int n) {
    for (int k = 0; k < n; ++k) bytes_.push_back(static_cast<char>((u >> (8 * k)) & 0xff));
  }
  std::string bytes_;
};

// format="binary": base64 of the UInt32 byte count followed by the data, encoded as one stream.
std::string binary_payload(const std::string& raw) {
  if (raw.size() > std::numeric_limits<std::uint32_t>::max())
    throw std::length_error("VTK snapshot: a data array of " + std::to_string(raw.size()) +
                            " bytes does not fit the UInt32 header (at most 4294967295)");
  std::string with_header;
  with_header.reserve(4 + raw.size());
  const auto n = static_cast<std::uint32_t>(raw.size());
  for (int k = 0; k < 4; ++k) with_header.push_back(static_cast<char>((n >> (8 * k)) & 0xff));
  with_header += raw;
  return base64_encode(with_header);
}

// One <DataArray>; `extra` is e.g. NumberOfComponents="3" or NumberOfTuples="1".
void data_array(std::string& out, const char* indent, const char* type, const char* name, const std::string& extra,
                const RawArray& raw) {
  out += indent;
  out += "<DataArray type=\"";
  out += type;
  out += "\" Name=\"";
  out += name;
  out += "\"";
  if (!extra.empty()) out += " " + extra;
  out += " format=\"binary\">";
  out += binary_payload(raw.bytes());
  out += "</DataArray>\n";
}

const char* const kHeader =
    "<?xml version=\"1.0\"?>\n"
    "<VTKFile type=\"PolyData\" version=\"1.0\" byte_order=\"LittleEndian\" header_type=\"UInt32\">\n"
    "  <PolyData>\n";
const char* const kFooter =
    "  </PolyData>\n"
    "</VTKFile>\n";

std::string numbered(const char* stem, int index) {
  if (index < 0 || index > 9999)
    throw std::invalid_argument("snapshot index = " + std::to_string(index) + ": allowed [0, 9999]");
  char buf[40];
  std::snprintf(buf, sizeof buf, "%s_%04d.vtp", stem, index);
  return buf;
}

/// The end of a Piece: its Points and one cell block (`cells`: "Verts" or "Polys").
void points_and_cells(std::string& out, const RawArray& points, const char* cells, const RawArray& connectivity,
                      const RawArray& offsets) {
  out += "      <Points>\n";
  data_array(out, "        ", "Float64", "Points", "NumberOfComponents=\"3\"", points);
  out += "      </Points>\n";
  out += std::string("      <") + cells + ">\n";
  data_array(out, "        ", "Int32", "connectivity", "", connectivity);
  data_array(out, "        ", "Int32", "offsets", "", offsets);
  out += std::string("      </") + cells + ">\n";
  out += "    </Piece>\n";
}

}  // namespace

std::string base64_encode(std::string_view bytes) {
  static constexpr char kAlphabet[] = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
  std::string out;
  out.reserve((bytes.size() + 2) / 3 * 4);
  std::size_t i = 0;
  for (; i + 3 <= bytes.size(); i += 3) {
    const std::uint32_t v = (std::uint32_t(std::uint8_t(bytes[i])) << 16) |
                            (std::uint32_t(std::uint8_t(bytes[i + 1])) << 8) | std::uint8_t(bytes[i + 2]);
    out += kAlphabet[(v >> 18) & 63];
    out += kAlphabet[(v >> 12) & 63];
    out += kAlphabet[(v >> 6) & 63];
    out += kAlphabet[v & 63];
  }
  const std::size_t rest = bytes.size() - i;
  if (rest > 0) {
    std::uint32_t v = std::uint32_t(std::uint8_t(bytes[i])) << 16;
    if (rest == 2) v |= std::uint32_t(std::uint8_t(bytes[i + 1])) << 8;
    out += kAlphabet[(v >> 18) & 63];
    out += kAlphabet[(v >> 12) & 63];
    out += rest == 2 ? kAlphabet[(v >> 6) & 63] : '=';
    out += '=';
  }
  return out;
}

std::vector<Vec3> sphere_velocities(const Simulation& sim) {
  const std::vector<Vec3>& x = sim.sphere_positions();
  const std::vector<int>& elem = sim.sphere_elements();
  std::vector<Vec3> v(x.size());
  for (std::size_t s = 0; s < x.size(); ++s) {
    const int e = elem[s];
    v[s] = sim.velocities()[e] + sim.angular_velocities()[e].cross(x[s] - sim.positions()[e]);
  }
  return v;
}

std::vector<double> sphere_contact_force_sums(const Simulation& sim) {
  const int ns = sim.sphere_count();
  std::vector<double> sum(ns, 0.0);
  // Pair slots of the current list; before the first step there are no forces yet.
  const NeighborList& list = sim.neighbor_list();
  const std::vector<PairReaction>& pf = sim.pair_forces();
  if (static_cast<int>(pf.size()) == list.pair_count()) {
    const std::vector<int>& pi = list.pair_i();
    const std::vector<int>& pj = list.partner();
    for (int p = 0; p < list.pair_count(); ++p) {
      const double f = pf[p].force.norm();
      sum[pi[p]] += f;
      sum[pj[p]] += f;
    }
  }
  if (sim.has_walls()) {
    const WallBox& box = sim.walls();
    const double ec = sim.material().contact_modulus;
    const std::vector<Vec3>& x = sim.sphere_positions();
    const std::vector<double>& r = sim.sphere_radii();
    for (int s = 0; s < ns; ++s)
      for (int a = 0; a < 3; ++a) {
        sum[s] += sphere_wall_force(ec, r[s], x[s][a] - box.wall(a, 0).position);
        sum[s] += sphere_wall_force(ec, r[s], box.wall(a, 1).position - x[s][a]);
      }
  }
  return sum;
}

std::string particles_vtp(const Simulation& sim, const SnapshotStamp& stamp) {
  const int ns = sim.sphere_count();
  const std::vector<Vec3> velocity = sphere_velocities(sim);
  const std::vector<double> force = sphere_contact_force_sums(sim);
  RawArray points, radius, element, vel, contact, connectivity, offsets;
  for (int s = 0; s < ns; ++s) {
    points.vec(sim.sphere_positions()[s]);
    radius.f64(sim.sphere_radii()[s]);
    element.i32(sim.element_id(sim.sphere_elements()[s]));
    vel.vec(velocity[s]);
    contact.f64(force[s]);
    connectivity.i32(s);
    offsets.i32(s + 1);
  }
  RawArray eps1, step, time;
  eps1.f64(stamp.eps1);
  step.i64(stamp.step);
  time.f64(stamp.time_s);

  const std::string n = std::to_string(ns);
  std::string out = kHeader;
  out.reserve(out.size() + 110 * static_cast<std::size_t>(ns) + 2048);
  out += "    <FieldData>\n";
  data_array(out, "      ", "Float64", "eps1", "NumberOfTuples=\"1\"", eps1);
  data_array(out, "      ", "Int64", "step", "NumberOfTuples=\"1\"", step);
  data_array(out, "      ", "Float64", "time_s", "NumberOfTuples=\"1\"", time);
  out += "    </FieldData>\n";
  out += "    <Piece NumberOfPoints=\"" + n + "\" NumberOfVerts=\"" + n +
         "\" NumberOfLines=\"0\" NumberOfStrips=\"0\" NumberOfPolys=\"0\">\n";
  out += "      <PointData Scalars=\"radius\" Vectors=\"velocity\">\n";
  data_array(out, "        ", "Float64", "radius", "", radius);
  data_array(out, "        ", "Int32", "element_id", "", element);
  data_array(out, "        ", "Float64", "velocity", "NumberOfComponents=\"3\"", vel);
  data_array(out, "        ", "Float64", "contact_force", "", contact);
  out += "      </PointData>\n";
  points_and_cells(out, points, "Verts", connectivity, offsets);
  out += kFooter;
  return out;
}

std::string walls_vtp(const WallBox& box) {
  // Corner c has bit a set when it is on the high wall of axis a.
  RawArray points;
  for (int c = 0; c < 8; ++c)
    for (int a = 0; a < 3; ++a) points.f64(box.wall(a, (c >> a) & 1).position);
  // Face of wall (axis, side): the 4 corners with bit axis == side, in a cycle around the face.
  RawArray connectivity, offsets, wall, stress;
  for (int k = 0; k < 6; ++k) {
    const int axis = k / 2, side = k % 2;
    const int u = 1 << ((axis + 1) % 3), v = 1 << ((axis + 2) % 3), base = side << axis;
    for (int corner : {base, base | u, base | u | v, base | v}) connectivity.i32(corner);
    offsets.i32(4 * (k + 1));
    wall.i32(k);
    stress.f64(box.walls()[k].stress);
  }
  std::string out = kHeader;
  out += "    <Piece NumberOfPoints=\"8\" NumberOfVerts=\"0\" NumberOfLines=\"0\" NumberOfStrips=\"0\" "
         "NumberOfPolys=\"6\">\n";
  out += "      <CellData Scalars=\"stress\">\n";
  data_array(out, "        ", "Int32", "wall", "", wall);
  data_array(out, "        ", "Float64", "stress", "", stress);
  out += "      </CellData>\n";
  points_and_cells(out, points, "Polys", connectivity, offsets);
  out += kFooter;
  return out;
}

std::string snapshots_pvd(const std::vector<PvdEntry>& entries) {
  std::string out =
      "<?xml version=\"1.0\"?>\n"
      "<VTKFile type=\"Collection\" version=\"0.1\" byte_order=\"LittleEndian\">\n"
      "  <Collection>\n";
  for (const PvdEntry& e : entries) {
    const std::string t = shown_number(e.strain_percent);  // %.10g: the strains users type
    out += "    <DataSet timestep=\"" + t + "\" group=\"\" part=\"0\" file=\"" + xml_escape(e.particles_file) +
           "\"/>\n";
    out += "    <DataSet timestep=\"" + t + "\" group=\"\" part=\"1\" file=\"" + xml_escape(e.walls_file) + "\"/>\n";
  }
  out +=
      "  </Collection>\n"
      "</VTKFile>\n";
  return out;
}

std::string particles_file_name(int index) { return numbered("particles", index); }
std::string walls_file_name(int index) { return numbered("walls", index); }

}  // namespace dem
