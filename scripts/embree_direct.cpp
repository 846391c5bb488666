// Closest hits of a Tandem ray file traced by Embree directly from C++, one thread: with the
// Embree 3 library that Mitsuba 3's PyPI package ships and traces with (`mitsuba/libembree3.so`),
// or built with `-DEMBREE4` against the Embree 4 of the PyPI package embreex. The same measure as `tandem trace --threads 1` without the Python layer of
// `embree_bench.py` (embreex), whose per-ray overhead is about a tenth of Embree's time on small
// scenes. Build and run through `scripts/embree-direct.sh`.
//
//   embree_direct MESH.obj RAYS.bin [--packet 1|8] [--quality medium|high] [--repeat N]
//                 [--hits FILE]
//
// MESH: OBJ positions and faces (polygons fan-triangulated in file order, as Tandem and
// embree_bench.py read them). RAYS: Tandem's ray format (per ray eight little-endian f32:
// origin, direction, tmin, tmax). Robust mode (RTC_SCENE_FLAG_ROBUST) as in Mitsuba; build
// quality medium (Embree's default) or high (Mitsuba's). `--packet 8` traces with rtcIntersect8
// (Mitsuba's LLVM variants trace their wavefront in packets of the vector width), rays in file
// order. Prints the median rate over `--repeat` runs (default 5). `--hits` writes per ray an i32
// triangle index (-1 for a miss) and an f32 t, Tandem's hit format.

#include <embree3/rtcore.h>
#ifdef EMBREE4
#include <dlfcn.h>
#endif

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <ctime>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

// Mitsuba builds its Embree inside `namespace mitsuba` (RTC_NAMESPACE).
#ifdef RTC_NAMESPACE_USE
RTC_NAMESPACE_USE
#endif

namespace {

#ifdef EMBREE4
// Built against Embree 4 (`-DEMBREE4`, linked with the library embreex ships): the scene API
// and the ray and hit layouts are Embree 3's, but the intersect calls take an optional
// arguments pointer instead of a context, so they are looked up by name with that signature.
// Embree 4 may append instance primitive IDs to the hit: the structs are padded.
using Intersect1 = void (*)(RTCScene, RTCRayHit*, void*);
using Intersect8 = void (*)(const int*, RTCScene, RTCRayHit8*, void*);
template <class F> F symbol(const char* name) {
    void* f = dlsym(RTLD_DEFAULT, name);
    if (!f) {
        std::fprintf(stderr, "embree_direct: %s not found in the Embree library\n", name);
        std::exit(2);
    }
    return reinterpret_cast<F>(f);
}
#endif

[[noreturn]] void fail(const std::string& what) {
    std::fprintf(stderr, "embree_direct: %s\n", what.c_str());
    std::exit(2);
}

struct Mesh {
    std::vector<float> vertices;     // x, y, z per vertex
    std::vector<uint32_t> triangles; // three vertex indices per triangle
};

Mesh read_obj(const std::string& path) {
    std::ifstream in(path);
    if (!in) fail(path + ": cannot open");
    Mesh m;
    std::string line;
    size_t lineno = 0;
    while (std::getline(in, line)) {
        ++lineno;
        std::istringstream s(line);
        std::string tag;
        if (!(s >> tag)) continue;
        if (tag == "v") {
            float x, y, z;
            if (!(s >> x >> y >> z)) fail(path + ":" + std::to_string(lineno) + ": bad vertex");
            m.vertices.insert(m.vertices.end(), {x, y, z});
        } else if (tag == "f") {
            std::vector<long> idx;
            std::string tok;
            long nv = long(m.vertices.size() / 3);
            while (s >> tok) {
                long i = std::strtol(tok.c_str(), nullptr, 10);
                long at = i > 0 ? i - 1 : nv + i;
                if (at < 0 || at >= nv) fail(path + ":" + std::to_string(lineno) + ": face index out of range");
                idx.push_back(at);
            }
            if (idx.size() < 3) fail(path + ":" + std::to_string(lineno) + ": face with fewer than 3 vertices");
            for (size_t k = 1; k + 1 < idx.size(); ++k)
                m.triangles.insert(m.triangles.end(), {uint32_t(idx[0]), uint32_t(idx[k]), uint32_t(idx[k + 1])});
        }
    }
    if (m.triangles.empty()) fail(path + ": no triangles");
    return m;
}

std::vector<float> read_rays(const std::string& path) {
    std::ifstream in(path, std::ios::binary | std::ios::ate);
    if (!in) fail(path + ": cannot open");
    auto size = size_t(in.tellg());
    if (size % 32) fail(path + ": size is not a multiple of 32 bytes per ray");
    std::vector<float> rays(size / 4);
    in.seekg(0);
    in.read(reinterpret_cast<char*>(rays.data()), std::streamsize(size));
    return rays;
}

float clamp_tmax(float t) { return std::min(t, 1e37f); }

} // namespace

int main(int argc, char** argv) {
    if (argc < 3) fail("usage: embree_direct MESH.obj RAYS.bin [--packet 1|8] [--quality medium|high] [--repeat N] [--hits FILE]");
    std::string mesh_path = argv[1], rays_path = argv[2], hits_path;
    int packet = 1, repeat = 5;
    bool high = false;
    for (int i = 3; i < argc; ++i) {
        std::string a = argv[i];
        if (i + 1 >= argc) fail(a + ": missing value");
        std::string v = argv[++i];
        if (a == "--packet") {
            packet = std::atoi(v.c_str());
            if (packet != 1 && packet != 8) fail("--packet: 1 or 8");
        } else if (a == "--quality") {
            if (v != "medium" && v != "high") fail("--quality: medium or high");
            high = v == "high";
        } else if (a == "--repeat") {
            repeat = std::max(1, std::atoi(v.c_str()));
        } else if (a == "--hits") {
            hits_path = v;
        } else {
            fail("unknown option " + a);
        }
    }

    Mesh mesh = read_obj(mesh_path);
    std::vector<float> rays = read_rays(rays_path);
    size_t n = rays.size() / 8;

    RTCDevice device = rtcNewDevice("threads=1");
    if (!device) fail("rtcNewDevice failed");
    auto t0 = std::chrono::steady_clock::now();
    RTCScene scene = rtcNewScene(device);
    rtcSetSceneFlags(scene, RTC_SCENE_FLAG_ROBUST);
    rtcSetSceneBuildQuality(scene, high ? RTC_BUILD_QUALITY_HIGH : RTC_BUILD_QUALITY_MEDIUM);
    RTCGeometry geom = rtcNewGeometry(device, RTC_GEOMETRY_TYPE_TRIANGLE);
    size_t nv = mesh.vertices.size() / 3, nt = mesh.triangles.size() / 3;
    auto* vb = static_cast<float*>(rtcSetNewGeometryBuffer(geom, RTC_BUFFER_TYPE_VERTEX, 0, RTC_FORMAT_FLOAT3, 12, nv));
    auto* ib = static_cast<uint32_t*>(rtcSetNewGeometryBuffer(geom, RTC_BUFFER_TYPE_INDEX, 0, RTC_FORMAT_UINT3, 12, nt));
    std::memcpy(vb, mesh.vertices.data(), 12 * nv);
    std::memcpy(ib, mesh.triangles.data(), 12 * nt);
    rtcCommitGeometry(geom);
    rtcAttachGeometry(scene, geom);
    rtcReleaseGeometry(geom);
    rtcCommitScene(scene);
    double build_ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
#ifdef EMBREE4
    const char* version = "4 (embreex's library)";
#else
    const char* version = RTC_VERSION_STRING " (Mitsuba's library)";
#endif
    std::printf("mesh %s: %zu triangles; Embree %s robust, %s quality, built in %.1f ms\n", mesh_path.c_str(), nt,
                version, high ? "high" : "medium", build_ms);

    std::vector<int32_t> prim(n);
    std::vector<float> tfar(n);
    std::vector<double> rates, cpu_rates;
#ifdef EMBREE4
    const auto intersect1 = symbol<Intersect1>("rtcIntersect1");
    const auto intersect8 = symbol<Intersect8>("rtcIntersect8");
#endif
    for (int rep = 0; rep < repeat; ++rep) {
#ifndef EMBREE4
        RTCIntersectContext ctx;
        rtcInitIntersectContext(&ctx);
#endif
        auto start = std::chrono::steady_clock::now();
        std::clock_t cpu0 = std::clock();
        if (packet == 8) {
            for (size_t i = 0; i < n; i += 8) {
                struct alignas(32) {
                    RTCRayHit8 rh;
                    unsigned pad[64];
                } padded;
                RTCRayHit8& rh = padded.rh;
                alignas(32) int valid[8];
                for (int l = 0; l < 8; ++l) {
                    size_t r = std::min(i + l, n - 1);
                    const float* q = &rays[8 * r];
                    valid[l] = i + l < n ? -1 : 0;
                    rh.ray.org_x[l] = q[0], rh.ray.org_y[l] = q[1], rh.ray.org_z[l] = q[2];
                    rh.ray.dir_x[l] = q[3], rh.ray.dir_y[l] = q[4], rh.ray.dir_z[l] = q[5];
                    rh.ray.tnear[l] = q[6], rh.ray.tfar[l] = clamp_tmax(q[7]);
                    rh.ray.time[l] = 0.0f, rh.ray.mask[l] = ~0u, rh.ray.flags[l] = 0;
                    rh.hit.geomID[l] = RTC_INVALID_GEOMETRY_ID;
                }
#ifdef EMBREE4
                intersect8(valid, scene, &rh, nullptr);
#else
                rtcIntersect8(valid, scene, &ctx, &rh);
#endif
                for (int l = 0; l < 8 && i + l < n; ++l) {
                    bool hit = rh.hit.geomID[l] != RTC_INVALID_GEOMETRY_ID;
                    prim[i + l] = hit ? int32_t(rh.hit.primID[l]) : -1;
                    tfar[i + l] = rh.ray.tfar[l];
                }
            }
        } else {
            for (size_t i = 0; i < n; ++i) {
                const float* q = &rays[8 * i];
                struct alignas(16) {
                    RTCRayHit rh;
                    unsigned pad[16];
                } padded;
                RTCRayHit& rh = padded.rh;
                rh.ray.org_x = q[0], rh.ray.org_y = q[1], rh.ray.org_z = q[2];
                rh.ray.dir_x = q[3], rh.ray.dir_y = q[4], rh.ray.dir_z = q[5];
                rh.ray.tnear = q[6], rh.ray.tfar = clamp_tmax(q[7]);
                rh.ray.time = 0.0f, rh.ray.mask = ~0u, rh.ray.flags = 0, rh.ray.id = 0;
                rh.hit.geomID = RTC_INVALID_GEOMETRY_ID;
#ifdef EMBREE4
                intersect1(scene, &rh, nullptr);
#else
                rtcIntersect1(scene, &ctx, &rh);
#endif
                bool hit = rh.hit.geomID != RTC_INVALID_GEOMETRY_ID;
                prim[i] = hit ? int32_t(rh.hit.primID) : -1;
                tfar[i] = rh.ray.tfar;
            }
        }
        double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
        double cpu = double(std::clock() - cpu0) / CLOCKS_PER_SEC;
        rates.push_back(double(n) / s);
        cpu_rates.push_back(double(n) / std::max(cpu, 1e-9));
    }
    size_t hits = size_t(std::count_if(prim.begin(), prim.end(), [](int32_t p) { return p >= 0; }));
    std::printf("rays %s: %zu rays, %zu hit (%.1f %%), 1 thread, closest hit, %s\n", rays_path.c_str(), n, hits,
                100.0 * double(hits) / double(n), packet == 8 ? "rtcIntersect8" : "rtcIntersect1");
    std::vector<double> sorted = rates;
    std::sort(sorted.begin(), sorted.end());
    std::printf("median %.2f Mrays/s over %d runs (runs:", sorted[sorted.size() / 2] / 1e6, repeat);
    for (double r : rates) std::printf(" %.2f", r / 1e6);
    std::printf(")\n");
    std::sort(cpu_rates.begin(), cpu_rates.end());
    std::printf("median %.2f Mrays per CPU-second\n", cpu_rates[cpu_rates.size() / 2] / 1e6);
    if (!hits_path.empty()) {
        std::ofstream out(hits_path, std::ios::binary);
        for (size_t i = 0; i < n; ++i) {
            float t = prim[i] >= 0 ? tfar[i] : INFINITY;
            out.write(reinterpret_cast<const char*>(&prim[i]), 4);
            out.write(reinterpret_cast<const char*>(&t), 4);
        }
        if (!out) fail(hits_path + ": write failed");
        std::printf("hits written to %s\n", hits_path.c_str());
    }
    rtcReleaseScene(scene);
    rtcReleaseDevice(device);
    return 0;
}
