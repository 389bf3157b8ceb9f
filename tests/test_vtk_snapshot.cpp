// VTK snapshots (dem/vtk_snapshot.hpp): the .vtp text of tiny hand-made states decodes back (XML
// located by hand, base64 decoded, UInt32 header checked) to exactly the state: positions, radii,
// element ids, velocities v + omega x r of a rotating clump, the contact force of two overlapping
// spheres (k_n * overlap), the wall box corners; the .pvd lists every file at its strain; and VTK's
// own reader (Debian's python3-vtk9, /usr/bin/python3) reads the files with the same values.
#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <string>
#include <vector>

#include "dem/contact_law.hpp"
#include "dem/element_template.hpp"
#include "dem/simulation.hpp"
#include "dem/vtk_snapshot.hpp"
#include "temp_dir.hpp"

namespace {

using dem::Vec3;

std::string base64_decode(const std::string& text) {
  auto value = [](char c) -> int {
    if (c >= 'A' && c <= 'Z') return c - 'A';
    if (c >= 'a' && c <= 'z') return c - 'a' + 26;
    if (c >= '0' && c <= '9') return c - '0' + 52;
    if (c == '+') return 62;
    if (c == '/') return 63;
    return -1;
  };
  std::string out;
  std::uint32_t acc = 0;
  int bits = 0;
  for (char c : text) {
    if (c == '=') break;
    const int v = value(c);
    if (v < 0) throw std::runtime_error(std::string("not base64: ") + c);
    acc = (acc << 6) | static_cast<std::uint32_t>(v);
    bits += 6;
    if (bits >= 8) {
      bits -= 8;
      out.push_back(static_cast<char>((acc >> bits) & 0xff));
    }
  }
  return out;
}

/// The raw bytes of DataArray `name` inside the element `section` (e.g. "<PointData"), header checked.
std::string array_bytes(const std::string& xml, const std::string& section, const std::string& name,
                        const std::string& type) {
  const std::size_t sec = xml.find(section);
  if (sec == std::string::npos) throw std::runtime_error("no " + section);
  const std::string tag = "<DataArray type=\"" + type + "\" Name=\"" + name + "\"";
  const std::size_t at = xml.find(tag, sec);
  if (at == std::string::npos) throw std::runtime_error("no " + type + " array " + name + " in " + section);
  const std::size_t open_end = xml.find('>', at);
  if (xml.substr(at, open_end - at).find("format=\"binary\"") == std::string::npos)
    throw std::runtime_error(name + " not binary");
  const std::size_t close = xml.find("</DataArray>", open_end);
  const std::string bytes = base64_decode(xml.substr(open_end + 1, close - open_end - 1));
  if (bytes.size() < 4) throw std::runtime_error(name + ": no header");
  std::uint32_t n = 0;
  for (int k = 0; k < 4; ++k) n |= static_cast<std::uint32_t>(static_cast<unsigned char>(bytes[k])) << (8 * k);
  if (n != bytes.size() - 4) throw std::runtime_error(name + ": header says " + std::to_string(n));
  return bytes.substr(4);
}

std::vector<double> f64s(const std::string& bytes) {
  std::vector<double> v(bytes.size() / 8);
  std::memcpy(v.data(), bytes.data(), bytes.size());  // the test machine is little-endian (x86-64)
  return v;
}
std::vector<std::int32_t> i32s(const std::string& bytes) {
  std::vector<std::int32_t> v(bytes.size() / 4);
  std::memcpy(v.data(), bytes.data(), bytes.size());
  return v;
}

TEST(VtkSnapshot, Base64KnownVectors) {
  EXPECT_EQ(dem::base64_encode(""), "");
  EXPECT_EQ(dem::base64_encode("f"), "Zg==");
  EXPECT_EQ(dem::base64_encode("fo"), "Zm8=");
  EXPECT_EQ(dem::base64_encode("foo"), "Zm9v");
  EXPECT_EQ(dem::base64_encode("foobar"), "Zm9vYmFy");
  EXPECT_EQ(dem::base64_encode(std::string("\xff\x00\x80", 3)), "/wCA");
}

// A 2R clump spinning about z and moving, plus a single sphere: every sphere's centre, radius,
// element id and v + omega x (x_s - x_c), written out by components.
TEST(VtkSnapshot, ParticlesDecodeToTheState) {
  dem::Simulation sim{dem::Material{}};
  const int two = sim.add_template(dem::ElementTemplate::standard(2, 0.5));
  const int one = sim.add_template(dem::ElementTemplate::standard(1, 0.0));
  const Vec3 c(0.1, 0.2, 0.3), v(1.0, -2.0, 0.5), w(0.0, 0.0, 4.0);
  sim.add_element(two, 0.01, c, dem::Quat::Identity(), v, w);
  sim.add_element(one, 0.02, Vec3(1, 1, 1), dem::Quat::Identity(), Vec3(0, 0, 3), Vec3(7, 8, 9));
  ASSERT_EQ(sim.sphere_count(), 3);

  const std::string xml = dem::particles_vtp(sim, dem::SnapshotStamp{0.0123, 42, 1.5});
  EXPECT_NE(xml.find("NumberOfPoints=\"3\" NumberOfVerts=\"3\""), std::string::npos);
  const auto pts = f64s(array_bytes(xml, "<Points", "Points", "Float64"));
  const auto rad = f64s(array_bytes(xml, "<PointData", "radius", "Float64"));
  const auto ids = i32s(array_bytes(xml, "<PointData", "element_id", "Int32"));
  const auto vel = f64s(array_bytes(xml, "<PointData", "velocity", "Float64"));
  const auto frc = f64s(array_bytes(xml, "<PointData", "contact_force", "Float64"));
  ASSERT_EQ(pts.size(), 9u);
  ASSERT_EQ(vel.size(), 9u);
  for (int s = 0; s < 3; ++s) {
    for (int a = 0; a < 3; ++a) EXPECT_EQ(pts[3 * s + a], sim.sphere_positions()[s][a]);
    EXPECT_EQ(rad[s], sim.sphere_radii()[s]);
    EXPECT_EQ(frc[s], 0.0) << "no contacts, no walls";
  }
  EXPECT_EQ(ids, (std::vector<std::int32_t>{0, 0, 1}));
  // The clump's spheres sit at c +- d (2R: |d| = ang R); omega = (0, 0, wz) gives
  // omega x d = (-wz dy, wz dx, 0).
  for (int s = 0; s < 2; ++s) {
    const Vec3 d = sim.sphere_positions()[s] - c;
    EXPECT_NEAR(d.norm(), 0.5 * 0.01, 1e-15) << "2R offsets are +-ang R";
    EXPECT_NEAR(vel[3 * s + 0], 1.0 - 4.0 * d[1], 1e-15);
    EXPECT_NEAR(vel[3 * s + 1], -2.0 + 4.0 * d[0], 1e-15);
    EXPECT_NEAR(vel[3 * s + 2], 0.5, 1e-15);
  }
  // The centred sphere moves with its element, whatever its spin.
  EXPECT_EQ(vel[6], 0.0);
  EXPECT_EQ(vel[7], 0.0);
  EXPECT_EQ(vel[8], 3.0);
  // Verts: one per point, and the stamp.
  EXPECT_EQ(i32s(array_bytes(xml, "<Verts", "connectivity", "Int32")), (std::vector<std::int32_t>{0, 1, 2}));
  EXPECT_EQ(i32s(array_bytes(xml, "<Verts", "offsets", "Int32")), (std::vector<std::int32_t>{1, 2, 3}));
  EXPECT_EQ(f64s(array_bytes(xml, "<FieldData", "eps1", "Float64")), std::vector<double>{0.0123});
  EXPECT_EQ(f64s(array_bytes(xml, "<FieldData", "time_s", "Float64")), std::vector<double>{1.5});
}

// Two spheres overlapping by delta, at rest: one step computes F = k_n delta (eq. 1-3: k_n the
// harmonic mean of E_c r_i and E_c r_j), on both, to rounding (relative 1e-12).
TEST(VtkSnapshot, ContactForceIsKnTimesOverlap) {
  dem::Material m;
  dem::Simulation sim{m};
  const int one = sim.add_template(dem::ElementTemplate::standard(1, 0.0));
  const double r1 = 0.01, r2 = 0.015, delta = 1e-4;
  sim.add_element(one, r1, Vec3(0, 0, 0));
  sim.add_element(one, r2, Vec3(r1 + r2 - delta, 0, 0));
  sim.set_time_step(1e-9);
  sim.step();
  const std::vector<double> frc = f64s(array_bytes(dem::particles_vtp(sim), "<PointData", "contact_force", "Float64"));
  const double expected = dem::pair_normal_stiffness(m.contact_modulus, r1, r2) * delta;
  ASSERT_EQ(frc.size(), 2u);
  EXPECT_NEAR(frc[0], expected, 1e-12 * expected);
  EXPECT_NEAR(frc[1], expected, 1e-12 * expected);

  // A wall pressing on a sphere adds E_c r / 2 * overlap (eq. 6) at the current positions.
  dem::Simulation walled{m};
  const int t = walled.add_template(dem::ElementTemplate::standard(1, 0.0));
  walled.add_element(t, r1, Vec3(r1 - delta, 0.5, 0.5));
  walled.set_walls(dem::WallBox(Vec3(0, 0, 0), Vec3(1, 1, 1)));
  const std::vector<double> fw =
      f64s(array_bytes(dem::particles_vtp(walled), "<PointData", "contact_force", "Float64"));
  const double wall_expected = dem::wall_normal_stiffness(m.contact_modulus, r1) * delta;
  ASSERT_EQ(fw.size(), 1u);
  EXPECT_NEAR(fw[0], wall_expected, 1e-9 * wall_expected);
}

// The 8 corners at the walls' positions; face k (wall 2 axis + side) lies in that wall's plane.
TEST(VtkSnapshot, WallsAreTheBoxAtTheWallPositions) {
  dem::WallBox box(Vec3(-1, -2, -3), Vec3(4, 5, 6));
  box.wall(2, 1).position = 5.5;  // moved since construction
  box.walls()[3].stress = 1234.5;
  const std::string xml = dem::walls_vtp(box);
  const auto pts = f64s(array_bytes(xml, "<Points", "Points", "Float64"));
  const auto conn = i32s(array_bytes(xml, "<Polys", "connectivity", "Int32"));
  const auto offs = i32s(array_bytes(xml, "<Polys", "offsets", "Int32"));
  const auto stress = f64s(array_bytes(xml, "<CellData", "stress", "Float64"));
  ASSERT_EQ(pts.size(), 24u);
  ASSERT_EQ(conn.size(), 24u);
  EXPECT_EQ(offs, (std::vector<std::int32_t>{4, 8, 12, 16, 20, 24}));
  EXPECT_EQ(stress[3], 1234.5);
  const double lo[3] = {-1, -2, -3}, hi[3] = {4, 5, 5.5};
  // Every corner of the box appears once.
  for (int c = 0; c < 8; ++c) {
    int found = 0;
    for (int p = 0; p < 8; ++p) {
      bool same = true;
      for (int a = 0; a < 3; ++a) same = same && pts[3 * p + a] == ((c >> a) & 1 ? hi[a] : lo[a]);
      found += same;
    }
    EXPECT_EQ(found, 1) << "corner " << c;
  }
  for (int k = 0; k < 6; ++k) {
    const int axis = k / 2;
    const double plane = k % 2 ? hi[axis] : lo[axis];
    for (int j = 0; j < 4; ++j) EXPECT_EQ(pts[3 * conn[4 * k + j] + axis], plane) << "face " << k;
    // The 4 corners are distinct and consecutive ones share an edge (differ in one coordinate).
    for (int j = 0; j < 4; ++j) {
      const int a = conn[4 * k + j], b = conn[4 * k + (j + 1) % 4];
      EXPECT_EQ(__builtin_popcount(static_cast<unsigned>(a ^ b)), 1) << "face " << k;
    }
  }
}

TEST(VtkSnapshot, PvdListsEveryFileWithItsStrain) {
  const std::string pvd = dem::snapshots_pvd({{0.0, dem::particles_file_name(0), dem::walls_file_name(0)},
                                              {0.5, dem::particles_file_name(1), dem::walls_file_name(1)},
                                              {20.0, dem::particles_file_name(2), dem::walls_file_name(2)}});
  EXPECT_NE(pvd.find("<VTKFile type=\"Collection\""), std::string::npos);
  EXPECT_NE(pvd.find("<DataSet timestep=\"0\" group=\"\" part=\"0\" file=\"particles_0000.vtp\"/>"), std::string::npos);
  EXPECT_NE(pvd.find("<DataSet timestep=\"0\" group=\"\" part=\"1\" file=\"walls_0000.vtp\"/>"), std::string::npos);
  EXPECT_NE(pvd.find("<DataSet timestep=\"0.5\" group=\"\" part=\"0\" file=\"particles_0001.vtp\"/>"),
            std::string::npos);
  EXPECT_NE(pvd.find("<DataSet timestep=\"20\" group=\"\" part=\"1\" file=\"walls_0002.vtp\"/>"), std::string::npos);
  EXPECT_THROW(dem::particles_file_name(10000), std::invalid_argument);
}

// The service's limit: one PutSnapshot message under dem-server's default --max-message-bytes
// (16 MiB). An 8,000-element 3R sample is 24,000 spheres; measured here (lattice, no contacts: the
// text's size does not depend on the values): bytes per sphere and the time to build the text.
TEST(VtkSnapshot, An8000Element3RSampleFitsOneMessage) {
  dem::Simulation sim{dem::Material{}};
  const int t = sim.add_template(dem::ElementTemplate::standard(3, 0.5));
  for (int i = 0; i < 20; ++i)
    for (int j = 0; j < 20; ++j)
      for (int k = 0; k < 20; ++k) sim.add_element(t, 0.01, Vec3(0.05 * i, 0.05 * j, 0.05 * k));
  sim.set_walls(dem::WallBox(Vec3(-0.05, -0.05, -0.05), Vec3(1.0, 1.0, 1.0)));
  ASSERT_EQ(sim.sphere_count(), 24000);
  const auto t0 = std::chrono::steady_clock::now();
  const std::string particles = dem::particles_vtp(sim);
  const std::string walls = dem::walls_vtp(sim.walls());
  const double ms = 1e3 * std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  const double per_sphere = static_cast<double>(particles.size()) / sim.sphere_count();
  std::printf("24000 spheres: particles %zu bytes (%.1f bytes/sphere), walls %zu bytes, %.1f ms\n", particles.size(),
              per_sphere, walls.size(), ms);
  // 76 raw bytes per sphere (3+1+3+1 doubles, element id, connectivity, offset), 4/3 in base64.
  EXPECT_NEAR(per_sphere, 76.0 * 4.0 / 3.0, 1.0);
  EXPECT_LT(particles.size() + walls.size() + 1024, std::size_t{16} << 20);
}

// VTK itself (vtkXMLPolyDataReader of Debian's python3-vtk9) reads both files with these values,
// and the .pvd parses as XML listing them. Fails when the package is missing (deploy/bootstrap.sh).
TEST(VtkSnapshot, VtkReaderAcceptsTheFiles) {
  dem::Simulation sim{dem::Material{}};
  const int two = sim.add_template(dem::ElementTemplate::standard(2, 0.5));
  sim.add_element(two, 0.01, Vec3(0.1, 0.2, 0.3), dem::Quat::Identity(), Vec3(1, 0, 0), Vec3(0, 0, 2));
  sim.add_element(two, 0.01, Vec3(0.3, 0.2, 0.3));
  sim.set_walls(dem::WallBox(Vec3(0, 0, 0), Vec3(0.4, 0.5, 0.6)));
  test_support::TempDir dir("dem-vtk");
  const auto write = [&](const std::string& name, const std::string& text) {
    std::ofstream(dir.file(name), std::ios::binary) << text;
  };
  write("particles_0000.vtp", dem::particles_vtp(sim, {0.01, 7, 0.25}));
  write("walls_0000.vtp", dem::walls_vtp(sim.walls()));
  write("snapshots.pvd", dem::snapshots_pvd({{1.0, "particles_0000.vtp", "walls_0000.vtp"}}));
  const std::string script = R"PY(
import sys, os, xml.etree.ElementTree as ET
from vtkmodules.vtkIOXML import vtkXMLPolyDataReader
from vtkmodules.util.numpy_support import vtk_to_numpy
d = sys.argv[1]
def read(name):
    r = vtkXMLPolyDataReader()
    r.SetFileName(os.path.join(d, name))
    r.Update()
    if r.GetErrorCode() != 0: sys.exit(name + ': error code %d' % r.GetErrorCode())
    return r.GetOutput()
p = read('particles_0000.vtp')
assert p.GetNumberOfPoints() == 4 and p.GetNumberOfVerts() == 4, (p.GetNumberOfPoints(), p.GetNumberOfVerts())
pd = p.GetPointData()
x = vtk_to_numpy(p.GetPoints().GetData())
c = (x[0] + x[1]) / 2
assert max(abs(c - (0.1, 0.2, 0.3))) < 1e-12 and abs(sum((x[0] - x[1]) ** 2) ** 0.5 - 0.01) < 1e-12, x
assert list(vtk_to_numpy(pd.GetArray('element_id'))) == [0, 0, 1, 1]
r = vtk_to_numpy(pd.GetArray('radius'))
assert len(r) == 4 and r[0] > 0 and all(abs(q - r[0]) < 1e-15 for q in r), r
v = vtk_to_numpy(pd.GetArray('velocity'))
assert v.shape == (4, 3), v
for s in (0, 1):
    off = x[s] - c
    assert max(abs(v[s] - (1 - 2 * off[1], 2 * off[0], 0))) < 1e-12, (v, off)
assert pd.GetArray('contact_force').GetNumberOfTuples() == 4
assert abs(p.GetFieldData().GetArray('eps1').GetValue(0) - 0.01) < 1e-15
assert p.GetFieldData().GetArray('step').GetValue(0) == 7
w = read('walls_0000.vtp')
assert w.GetNumberOfPoints() == 8 and w.GetNumberOfPolys() == 6
b = w.GetBounds()
assert b == (0.0, 0.4, 0.0, 0.5, 0.0, 0.6), b
assert w.GetCellData().GetArray('stress').GetNumberOfTuples() == 6
sets = ET.parse(os.path.join(d, 'snapshots.pvd')).getroot().find('Collection').findall('DataSet')
assert [(s.get('timestep'), s.get('part'), s.get('file')) for s in sets] == [('1', '0', 'particles_0000.vtp'), ('1', '1', 'walls_0000.vtp')]
print('vtk reader: ok')
)PY";
  write("check.py", script);
  const std::string cmd = "/usr/bin/python3 " + dir.file("check.py") + " " + dir.file("") + " 2>&1";
  const int rc = std::system(cmd.c_str());
  ASSERT_EQ(rc, 0) << "VTK's reader refused the files (or python3-vtk9 is missing: deploy/bootstrap.sh): " << cmd;
}

}  // namespace
