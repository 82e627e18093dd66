/* shellmesh bench peer: OpenVDB mesh-to-volume on our grid's voxel size, conversion timed alone.
 * Usage: vdb_sdf [-n RUNS] [-c SAMPLES] [-t THREADS] [-p PAD] mesh.obj N dense|narrow|box
 * dense: whole interior + PAD voxels outside; narrow: 3 voxels each side; box: whole interior +
 * an exterior band reaching our grid's corners. Prints one JSON line: voxels, median seconds,
 * band widths, max error in cells vs brute force. */
#include <openvdb/openvdb.h>
#include <openvdb/tools/MeshToVolume.h>
#include <tbb/global_control.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <ctime>
#include <fstream>
#include <limits>
#include <memory>
#include <random>
#include <sstream>
#include <string>
#include <vector>

namespace {

struct Mesh {
    std::vector<openvdb::Vec3s> pts;
    std::vector<openvdb::Vec3I> tris;
};

/* "v x y z" and "f a b c ..." (a, a/t, a/t/n, negative indices), polygons as fans. */
bool read_obj(const char *path, Mesh &m)
{
    std::ifstream in(path);
    std::string line;
    if (!in)
        return false;
    while (std::getline(in, line)) {
        std::istringstream s(line);
        std::string tag;
        s >> tag;
        if (tag == "v") {
            double x, y, z;
            s >> x >> y >> z;
            m.pts.emplace_back(float(x), float(y), float(z));
        } else if (tag == "f") {
            std::vector<long> idx;
            std::string tok;
            while (s >> tok) {
                long i = std::strtol(tok.c_str(), nullptr, 10);
                idx.push_back(i > 0 ? i - 1 : long(m.pts.size()) + i);
            }
            for (size_t k = 1; k + 1 < idx.size(); k++)
                m.tris.emplace_back(openvdb::Index32(idx[0]), openvdb::Index32(idx[k]),
                                    openvdb::Index32(idx[k + 1]));
        }
    }
    for (const auto &t : m.tris)
        for (int k = 0; k < 3; k++)
            if (t[k] >= m.pts.size())
                return false;
    return !m.tris.empty();
}

using V3 = openvdb::Vec3d;

/* Squared distance from p to triangle abc: the closest point is found by the Voronoi region
 * of p (vertex, edge or face), using barycentric coordinates from dot products. */
double dist2_tri(const V3 &p, const V3 &a, const V3 &b, const V3 &c)
{
    V3 ab = b - a, ac = c - a, ap = p - a;
    double d1 = ab.dot(ap), d2 = ac.dot(ap);
    if (d1 <= 0 && d2 <= 0)
        return (p - a).lengthSqr();
    V3 bp = p - b;
    double d3 = ab.dot(bp), d4 = ac.dot(bp);
    if (d3 >= 0 && d4 <= d3)
        return (p - b).lengthSqr();
    double vc = d1 * d4 - d3 * d2;
    if (vc <= 0 && d1 >= 0 && d3 <= 0) {
        double t = d1 / (d1 - d3);
        return (p - (a + ab * t)).lengthSqr();
    }
    V3 cp = p - c;
    double d5 = ab.dot(cp), d6 = ac.dot(cp);
    if (d6 >= 0 && d5 <= d6)
        return (p - c).lengthSqr();
    double vb = d5 * d2 - d1 * d6;
    if (vb <= 0 && d2 >= 0 && d6 <= 0) {
        double t = d2 / (d2 - d6);
        return (p - (a + ac * t)).lengthSqr();
    }
    double va = d3 * d6 - d5 * d4;
    if (va <= 0 && (d4 - d3) >= 0 && (d5 - d6) >= 0) {
        double t = (d4 - d3) / ((d4 - d3) + (d5 - d6));
        return (p - (b + (c - b) * t)).lengthSqr();
    }
    double den = 1.0 / (va + vb + vc);
    double v = vb * den, w = vc * den;
    return (p - (a + ab * v + ac * w)).lengthSqr();
}

double brute_distance(const Mesh &m, const V3 &p)
{
    double best = std::numeric_limits<double>::max();
    for (const auto &t : m.tris)
        best = std::min(best, dist2_tri(p, V3(m.pts[t[0]]), V3(m.pts[t[1]]), V3(m.pts[t[2]])));
    return std::sqrt(best);
}

double now()
{
    using clk = std::chrono::steady_clock;
    return std::chrono::duration<double>(clk::now().time_since_epoch()).count();
}

/* CPU seconds of all threads of the process */
double cpu_now()
{
    timespec ts;
    clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
    return double(ts.tv_sec) + 1e-9 * double(ts.tv_nsec);
}

double median(std::vector<double> v)
{
    std::sort(v.begin(), v.end());
    size_t n = v.size();
    return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

void usage()
{
    std::fprintf(stderr, "usage: vdb_sdf [-n RUNS] [-c SAMPLES] [-t THREADS] [-p PAD] "
                         "mesh.obj N dense|narrow\n");
}

} // namespace

int main(int argc, char **argv)
{
    int runs = 3, samples = 0, threads = 0, pad = 3, ai = 1;
    while (ai + 1 < argc && argv[ai][0] == '-') {
        int v = std::atoi(argv[ai + 1]);
        switch (argv[ai][1]) {
        case 'n': runs = std::max(1, v); break;
        case 'c': samples = std::max(0, v); break;
        case 't': threads = std::max(0, v); break;
        case 'p': pad = std::max(0, v); break;
        default: usage(); return 2;
        }
        ai += 2;
    }
    if (argc - ai != 3) {
        usage();
        return 2;
    }
    const char *path = argv[ai];
    int n = std::atoi(argv[ai + 1]);
    const char *mode = argv[ai + 2];
    bool box = std::strcmp(mode, "box") == 0, dense = box || std::strcmp(mode, "dense") == 0;
    if (n - 2 * pad < 2 || (!dense && std::strcmp(mode, "narrow") != 0)) {
        usage();
        return 2;
    }
    Mesh m;
    if (!read_obj(path, m)) {
        std::fprintf(stderr, "vdb_sdf: cannot read %s\n", path);
        return 3;
    }
    std::unique_ptr<tbb::global_control> tc;
    if (threads > 0)
        tc.reset(new tbb::global_control(tbb::global_control::max_allowed_parallelism,
                                         size_t(threads)));
    openvdb::initialize();

    /* Our grid (core/sdf.c): cubic cells h = longest side / (N - 2 pad), mesh centred,
     * node (i, j, k) at origin + h (i, j, k). VDB voxel centres sit on integer index
     * coordinates, so the same transform puts them on our nodes. */
    V3 lo(1e300), hi(-1e300);
    for (const auto &p : m.pts)
        for (int a = 0; a < 3; a++) {
            lo[a] = std::min(lo[a], double(p[a]));
            hi[a] = std::max(hi[a], double(p[a]));
        }
    double L = std::max({hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2]});
    double h = L / double(n - 2 * pad);
    V3 origin;
    int cells[3];
    for (int a = 0; a < 3; a++) {
        cells[a] = int(std::ceil((hi[a] - lo[a]) / h - 1e-9)) + 2 * pad;
        origin[a] = 0.5 * (lo[a] + hi[a]) - 0.5 * cells[a] * h;
    }
    long long our_nodes = 1LL * (cells[0] + 1) * (cells[1] + 1) * (cells[2] + 1);

    /* dense: the interior and our padding outside; box: the exterior band reaches the
     * farthest corner of our node box (a ball around the mesh, more voxels than our box) */
    float ex = 3.0f, in = 3.0f;
    if (dense) {
        ex = float(std::max(pad, 1));
        in = std::numeric_limits<float>::max();
    }
    if (box) {
        double far = 0;
        for (int c = 0; c < 8; c++) {
            V3 p(origin[0] + ((c & 1) ? cells[0] * h : 0), origin[1] + ((c & 2) ? cells[1] * h : 0),
                 origin[2] + ((c & 4) ? cells[2] * h : 0));
            far = std::max(far, brute_distance(m, p));
        }
        ex = float(std::ceil(far / h) + 1.0);
    }

    auto xf = openvdb::math::Transform::createLinearTransform(h);
    xf->postTranslate(origin);
    std::vector<openvdb::Vec4I> quads;
    std::vector<double> times, cpus;
    openvdb::FloatGrid::Ptr grid;
    for (int r = 0; r < runs; r++) {
        grid.reset();
        double t0 = now(), c0 = cpu_now();
        grid = openvdb::tools::meshToSignedDistanceField<openvdb::FloatGrid>(*xf, m.pts, m.tris,
                                                                            quads, ex, in);
        times.push_back(now() - t0);
        cpus.push_back(cpu_now() - c0);
    }
    double med = median(times), med_cpu = median(cpus);

    /* accuracy: |phi| at random active voxels against the brute-force distance */
    double maxerr = -1;
    long long checked = 0;
    if (samples > 0) {
        std::mt19937_64 rng(12345);
        std::vector<openvdb::Coord> pick;
        long long seen = 0;
        for (auto it = grid->cbeginValueOn(); it; ++it, ++seen) {
            if (long(pick.size()) < samples)
                pick.push_back(it.getCoord());
            else {
                long long j = std::uniform_int_distribution<long long>(0, seen)(rng);
                if (j < samples)
                    pick[size_t(j)] = it.getCoord();
            }
        }
        auto acc = grid->getConstAccessor();
        maxerr = 0;
        for (const auto &c : pick) {
            V3 w = xf->indexToWorld(c);
            double e = std::fabs(std::fabs(double(acc.getValue(c))) - brute_distance(m, w)) / h;
            maxerr = std::max(maxerr, e);
            checked++;
        }
    }
    std::printf("{\"voxels\": %llu, \"seconds\": %.6f, \"cpu_seconds\": %.6f, \"runs\": %d, "
                "\"h\": %.9g, "
                "\"ex_band\": %.6g, \"in_band\": %s, \"our_nodes\": %lld, \"grid_mb\": %.3f, "
                "\"checked\": %lld, \"maxerr_cells\": %s, \"openvdb\": \"%s\"}\n",
                (unsigned long long)grid->activeVoxelCount(), med, med_cpu, runs, h, double(ex),
                dense ? "\"max\"" : "3", our_nodes, double(grid->memUsage()) / 1048576.0, checked,
                maxerr < 0 ? "null" : std::to_string(maxerr).c_str(),
                openvdb::getLibraryAbiVersionString());
    return 0;
}
