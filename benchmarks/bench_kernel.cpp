// Times cobotsafe::scale() on scene files written by benchmarks/scenes.py and prints p50, p99 and
// worst per call, the pairs per second, the machine and the compiler flags.
//
//   cobotsafe_bench SCENE.bin [repetitions] [criterion mixed|ssm|pfl] [prune 1|0] [per_point 0|1] [threads]
//                   [input human|records|loaded]
// input: the scene's float64 HumanView (default); its cloud as a depth camera's PointCloud2 records (float32 x, y, z
// and a uint16 region code, 16 bytes a point; the regions are the scene's distinct (c, 1/m_H) pairs) read in place
// (LabelledCloudView, docs/design.md §18); or the same records converted by load_labelled_cloud on the workspace's
// threads in every call before scale() on the HumanView (the monitor's path before it read clouds in place).
#include <algorithm>
#include <chrono>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <map>
#include <string>
#include <vector>

#include "cobotsafe/cloud.hpp"
#include "cobotsafe/cobotsafe.hpp"

namespace {

#ifndef COBOTSAFE_BENCH_FLAGS
#define COBOTSAFE_BENCH_FLAGS "unknown"
#endif

struct Scene {
    std::uint64_t segments = 0, points = 0;
    double stop_time = 0.5, min_distance = 0.05;
    std::vector<double> a, b, va, vb, maa, mab, mbb, radius, xyz, c, h;
};

// Layout (little-endian): "CSSCENE1", uint64 L, uint64 N, float64 stop_time, min_distance, then the
// arrays a b va vb (L*3) maa mab mbb (L*9) radius (L) points (N*3) c (N) inv_human_mass (N).
bool read_scene(const char* path, Scene& s) {
    std::ifstream in(path, std::ios::binary);
    char magic[8];
    if (!in.read(magic, 8) || std::memcmp(magic, "CSSCENE1", 8) != 0) return false;
    in.read(reinterpret_cast<char*>(&s.segments), 8);
    in.read(reinterpret_cast<char*>(&s.points), 8);
    in.read(reinterpret_cast<char*>(&s.stop_time), 8);
    in.read(reinterpret_cast<char*>(&s.min_distance), 8);
    auto load = [&in](std::vector<double>& v, std::size_t n) {
        v.resize(n);
        in.read(reinterpret_cast<char*>(v.data()), static_cast<std::streamsize>(n * sizeof(double)));
    };
    const std::size_t L = s.segments, N = s.points;
    load(s.a, 3 * L);
    load(s.b, 3 * L);
    load(s.va, 3 * L);
    load(s.vb, 3 * L);
    load(s.maa, 9 * L);
    load(s.mab, 9 * L);
    load(s.mbb, 9 * L);
    load(s.radius, L);
    load(s.xyz, 3 * N);
    load(s.c, N);
    load(s.h, N);
    return static_cast<bool>(in);
}

std::string cpu_model() {
    std::ifstream in("/proc/cpuinfo");
    std::string line;
    while (std::getline(in, line))
        if (line.rfind("model name", 0) == 0) return line.substr(line.find(':') + 2);
    return "unknown CPU";
}

}  // namespace

int main(int argc, char** argv) {
    if (argc < 2) {
        std::fprintf(stderr, "usage: %s SCENE.bin [repetitions] [mixed|ssm|pfl] [prune 1|0] [per_point 0|1] [threads]\n", argv[0]);
        return 2;
    }
    Scene scene;
    if (!read_scene(argv[1], scene)) {
        std::fprintf(stderr, "cannot read scene %s\n", argv[1]);
        return 2;
    }
    const int reps = argc > 2 ? std::atoi(argv[2]) : 1000;
    cobotsafe::Parameters params;
    // The scene files carry segments without the robot's kinetic energy: the two-body model, as every kernel figure
    // of docs/benchmarks.md and docs/benchmarks-history.md (the energy model runs the same solver on rank-1 blocks
    // after one pass over the inputs).
    params.impact_model = cobotsafe::ImpactModel::two_body;
    params.stop_time = scene.stop_time;
    params.min_distance = scene.min_distance;
    if (argc > 3) {
        const std::string crit = argv[3];
        params.criterion = crit == "ssm" ? cobotsafe::Criterion::ssm
                           : crit == "pfl" ? cobotsafe::Criterion::pfl
                                           : cobotsafe::Criterion::mixed;
    }
    if (argc > 4) params.prune = std::atoi(argv[4]) != 0;
    if (argc > 5) params.per_point = std::atoi(argv[5]) != 0;  // every point's delta too, as for the web view
    const std::size_t threads = argc > 6 ? static_cast<std::size_t>(std::atoi(argv[6])) : 1;  // Workspace threads

    cobotsafe::SegmentsView seg;
    seg.count = scene.segments;
    seg.a = scene.a.data();
    seg.b = scene.b.data();
    seg.va = scene.va.data();
    seg.vb = scene.vb.data();
    seg.maa = scene.maa.data();
    seg.mab = scene.mab.data();
    seg.mbb = scene.mbb.data();
    seg.radius = scene.radius.data();
    cobotsafe::HumanView human;
    human.count = scene.points;
    human.points = scene.xyz.data();
    human.c = scene.c.data();
    human.inv_human_mass = scene.h.data();

    const std::string input = argc > 7 ? argv[7] : "human";
    if (input != "human" && input != "records" && input != "loaded") {
        std::fprintf(stderr, "input = %s: expected human, records or loaded\n", input.c_str());
        return 2;
    }
    // The cloud as PointCloud2 records: float32 x, y, z at 0, 4, 8, the region code (uint16) at 12.
    const std::size_t N = scene.points;
    std::vector<unsigned char> records(16 * N);
    std::vector<double> region_c, region_h;
    std::map<std::pair<double, double>, std::uint16_t> region_of;
    for (std::size_t i = 0; i < N; ++i) {
        const auto key = std::make_pair(scene.c[i], scene.h[i]);
        auto found = region_of.find(key);
        if (found == region_of.end()) {
            found = region_of.emplace(key, static_cast<std::uint16_t>(region_c.size())).first;
            region_c.push_back(key.first);
            region_h.push_back(key.second);
        }
        for (int a = 0; a < 3; ++a) {
            const float x = static_cast<float>(scene.xyz[3 * i + a]);
            std::memcpy(records.data() + 16 * i + 4 * a, &x, 4);
        }
        std::memcpy(records.data() + 16 * i + 12, &found->second, 2);
    }
    cobotsafe::LabelledCloudView view;
    view.count = N;
    view.xyz = records.data();
    view.xyz_stride = 16;
    view.label = records.data() + 12;
    view.label_stride = 16;
    view.regions = region_c.size();
    view.region_c = region_c.data();
    view.region_inv_human_mass = region_h.data();
    std::vector<double> loaded_points(3 * N), loaded_c(N), loaded_h(N);
    cobotsafe::HumanView loaded;
    loaded.count = N;
    loaded.points = loaded_points.data();
    loaded.c = loaded_c.data();
    loaded.inv_human_mass = loaded_h.data();

    cobotsafe::Workspace ws(scene.segments, scene.points, threads);
    cobotsafe::Result result;
    const auto call = [&] {
        if (input == "records") return cobotsafe::scale(seg, view, params, ws, result);
        if (input == "loaded") {
            cobotsafe::load_labelled_cloud(ws, N, cobotsafe::Strided<float>{records.data(), 16, 4},
                                           cobotsafe::Strided<std::uint16_t>{records.data() + 12, 16, 2},
                                           region_c.data(), region_h.data(), region_c.size(), loaded_points.data(),
                                           loaded_c.data(), loaded_h.data());
            return cobotsafe::scale(seg, loaded, params, ws, result);
        }
        return cobotsafe::scale(seg, human, params, ws, result);
    };
    for (int i = 0; i < std::min(reps, 20); ++i) call();  // warm-up

    std::vector<double> us(static_cast<std::size_t>(reps));
    for (int i = 0; i < reps; ++i) {
        const auto t0 = std::chrono::steady_clock::now();
        call();
        const auto t1 = std::chrono::steady_clock::now();
        us[static_cast<std::size_t>(i)] = std::chrono::duration<double, std::micro>(t1 - t0).count();
    }
    std::vector<double> sorted = us;
    std::sort(sorted.begin(), sorted.end());
    auto pct = [&sorted](double q) {
        return sorted[std::min(sorted.size() - 1, static_cast<std::size_t>(q * static_cast<double>(sorted.size())))];
    };
    const double pairs = static_cast<double>(scene.segments) * static_cast<double>(scene.points);
    // One JSON line, read by benchmarks/run_all.py.
    std::printf(
        "{\"scene\": \"%s\", \"segments\": %llu, \"points\": %llu, \"repetitions\": %d, \"criterion\": %d, "
        "\"prune\": %d, \"per_point\": %d, \"threads\": %zu, \"input\": \"%s\", \"p50_us\": %.3f, \"p99_us\": %.3f, \"worst_us\": %.3f, \"pairs_per_s_p50\": %.4g, "
        "\"delta\": %.17g, \"segment\": %d, \"point\": %d, \"pairs_solved\": %zu, \"reordered\": %d, \"status\": \"%s\", "
        "\"cpu\": \"%s\", \"compiler\": \"%s\", \"flags\": \"%s\"}\n",
        argv[1], static_cast<unsigned long long>(scene.segments), static_cast<unsigned long long>(scene.points), reps,
        static_cast<int>(params.criterion), params.prune ? 1 : 0, params.per_point ? 1 : 0, threads, input.c_str(), pct(0.5), pct(0.99), sorted.back(),
        pairs / (pct(0.5) * 1e-6), result.delta, result.limiting.segment, result.limiting.point, result.pairs_solved,
        result.reordered ? 1 : 0, cobotsafe::status_name(result.status), cpu_model().c_str(), __VERSION__, COBOTSAFE_BENCH_FLAGS);
    return result.status == cobotsafe::Status::ok ? 0 : 1;
}
