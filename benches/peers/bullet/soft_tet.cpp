// Bullet's soft bodies on a TetGen tet mesh: time per step, and the time of its link cut.
//
//   soft_tet MESH.node MESH.ele [steps] [piterations]
//
// Builds one btSoftBody from the tets (a link per unique tet edge, a tetra per tet,
// boundary faces for collision), total mass 1 per node on average, the nodes in the
// bottom 10 % of the bounding box (z) fixed, gravity -9.81 z, in a
// btSoftRigidDynamicsWorld; times `steps` calls of stepSimulation(1e-3, 0) (one internal
// step each) after 5 warm-up steps; then cuts every link that crosses the plane x = mid
// (btSoftBody::cutLink at the crossing), timing the whole cut and per link. Prints one
// `key value` line per figure (parsed by run.sh). Single-threaded (Bullet's soft-body
// solver is).
#include <btBulletDynamicsCommon.h>
#include <BulletSoftBody/btSoftBody.h>
#include <BulletSoftBody/btSoftBodyHelpers.h>
#include <BulletSoftBody/btSoftRigidDynamicsWorld.h>
#include <BulletSoftBody/btSoftBodyRigidBodyCollisionConfiguration.h>
#include <BulletSoftBody/btDefaultSoftBodySolver.h>

#include <algorithm>
#include <array>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <map>
#include <set>
#include <sstream>
#include <string>
#include <vector>

static bool data_line(std::ifstream& f, std::string& line) {
  while (std::getline(f, line)) {
    auto p = line.find_first_not_of(" \t\r");
    if (p == std::string::npos || line[p] == '#') continue;
    return true;
  }
  return false;
}

static double now_s() {
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

int main(int argc, char** argv) {
  if (argc < 3) {
    std::fprintf(stderr, "usage: %s MESH.node MESH.ele [steps] [piterations]\n", argv[0]);
    return 2;
  }
  int steps = argc > 3 ? std::atoi(argv[3]) : 50;
  int piter = argc > 4 ? std::atoi(argv[4]) : 1;
  std::ifstream fn(argv[1]), fe(argv[2]);
  std::string line;
  if (!fn || !data_line(fn, line)) { std::fprintf(stderr, "cannot read %s\n", argv[1]); return 2; }
  int nn = 0, dim = 0;
  std::istringstream(line) >> nn >> dim;
  std::vector<btVector3> x(nn);
  int base = -1;
  for (int i = 0; i < nn; ++i) {
    if (!data_line(fn, line)) { std::fprintf(stderr, "%s: short\n", argv[1]); return 2; }
    std::istringstream s(line);
    int id; double a, b, c;
    s >> id >> a >> b >> c;
    if (base < 0) base = id;  // 0- or 1-based
    if (id - base < 0 || id - base >= nn) { std::fprintf(stderr, "bad node id %d\n", id); return 2; }
    x[id - base] = btVector3(a, b, c);
  }
  if (!fe || !data_line(fe, line)) { std::fprintf(stderr, "cannot read %s\n", argv[2]); return 2; }
  int nt = 0;
  std::istringstream(line) >> nt;
  std::vector<std::array<int, 4>> tets(nt);
  for (int i = 0; i < nt; ++i) {
    if (!data_line(fe, line)) { std::fprintf(stderr, "%s: short\n", argv[2]); return 2; }
    std::istringstream s(line);
    int id;
    s >> id;
    for (int k = 0; k < 4; ++k) {
      s >> tets[i][k];
      tets[i][k] -= base;
      if (tets[i][k] < 0 || tets[i][k] >= nn) { std::fprintf(stderr, "bad tet %d\n", i); return 2; }
    }
  }

  btSoftBodyRigidBodyCollisionConfiguration conf;
  btCollisionDispatcher dispatcher(&conf);
  btDbvtBroadphase broadphase;
  btSequentialImpulseConstraintSolver solver;
  btDefaultSoftBodySolver softSolver;
  btSoftRigidDynamicsWorld world(&dispatcher, &broadphase, &solver, &conf, &softSolver);
  world.setGravity(btVector3(0, 0, -9.81));
  btSoftBodyWorldInfo& info = world.getWorldInfo();
  info.m_gravity = btVector3(0, 0, -9.81);
  info.m_sparsesdf.Initialize();

  double t0 = now_s();
  std::vector<btScalar> masses(nn, 1.0);
  btSoftBody* sb = new btSoftBody(&info, nn, x.data(), masses.data());
  std::set<std::pair<int, int>> edges;
  std::map<std::array<int, 3>, int> faces;
  static const int E[6][2] = {{0, 1}, {0, 2}, {0, 3}, {1, 2}, {1, 3}, {2, 3}};
  static const int F[4][3] = {{0, 1, 2}, {0, 1, 3}, {0, 2, 3}, {1, 2, 3}};
  for (auto& t : tets) {
    for (auto& e : E) edges.insert({std::min(t[e[0]], t[e[1]]), std::max(t[e[0]], t[e[1]])});
    for (auto& f : F) {
      std::array<int, 3> k = {t[f[0]], t[f[1]], t[f[2]]};
      std::sort(k.begin(), k.end());
      faces[k]++;
    }
    sb->appendTetra(t[0], t[1], t[2], t[3]);
  }
  for (auto& e : edges) sb->appendLink(e.first, e.second, 0, false);
  int nfaces = 0;
  for (auto& kv : faces)
    if (kv.second == 1) {
      sb->appendFace(kv.first[0], kv.first[1], kv.first[2]);
      ++nfaces;
    }
  sb->m_materials[0]->m_kLST = 0.5;
  sb->m_cfg.piterations = piter;
  sb->m_cfg.kDP = 0.01;
  btVector3 lo = x[0], hi = x[0];
  for (auto& p : x) { lo.setMin(p); hi.setMax(p); }
  double floor = lo.z() + 0.1 * (hi.z() - lo.z());
  int fixed = 0;
  for (int i = 0; i < nn; ++i)
    if (x[i].z() <= floor) { sb->setMass(i, 0); ++fixed; }
  world.addSoftBody(sb);
  double build = now_s() - t0;

  for (int i = 0; i < 5; ++i) world.stepSimulation(1e-3, 0, 1e-3);
  std::vector<double> st;
  for (int i = 0; i < steps; ++i) {
    double t = now_s();
    world.stepSimulation(1e-3, 0, 1e-3);
    st.push_back(now_s() - t);
  }
  std::sort(st.begin(), st.end());

  // Cut every link crossing x = mid.
  double mid = 0.5 * (lo.x() + hi.x());
  std::vector<std::pair<int, int>> crossing;
  std::vector<double> where;
  for (int i = 0; i < sb->m_links.size(); ++i) {
    const auto& l = sb->m_links[i];
    int a = int(l.m_n[0] - &sb->m_nodes[0]), b = int(l.m_n[1] - &sb->m_nodes[0]);
    double xa = l.m_n[0]->m_x.x(), xb = l.m_n[1]->m_x.x();
    if ((xa - mid) * (xb - mid) < 0) {
      crossing.push_back({a, b});
      where.push_back((mid - xa) / (xb - xa));
    }
  }
  int links_before = sb->m_links.size(), nodes_before = sb->m_nodes.size();
  double tc = now_s();
  int cut = 0;
  for (size_t i = 0; i < crossing.size(); ++i)
    if (sb->cutLink(crossing[i].first, crossing[i].second, where[i])) ++cut;
  double cut_s = now_s() - tc;
  // One step after the cut.
  double ta = now_s();
  world.stepSimulation(1e-3, 0, 1e-3);
  double after = now_s() - ta;

  std::printf("nodes %d\ntets %d\nlinks %d\nfaces %d\nfixed %d\nbuild_ms %.3f\n", nn, nt, links_before, nfaces,
              fixed, build * 1e3);
  std::printf("piterations %d\nstep_median_ms %.4f\nstep_min_ms %.4f\n", piter, st[st.size() / 2] * 1e3,
              st[0] * 1e3);
  std::printf("links_crossing %zu\nlinks_cut %d\ncut_total_ms %.3f\ncut_per_link_us %.3f\n", crossing.size(), cut,
              cut_s * 1e3, cut ? cut_s * 1e6 / cut : 0.0);
  std::printf("nodes_after %d\nlinks_after %d\nstep_after_cut_ms %.4f\n", (int)sb->m_nodes.size(),
              (int)sb->m_links.size(), after * 1e3);
  (void)nodes_before;
  world.removeSoftBody(sb);
  delete sb;
  return 0;
}
