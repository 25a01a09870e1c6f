// A seeded random-mutation driver for fuzz_scene.cpp, for builds without libFuzzer (and under
// the GCC sanitizer build): mutates the shipped scenes with byte edits, line edits, extreme
// values and "#set" overrides, and feeds each to the target. Deterministic for a given seed.
//
// Usage: fuzz_driver SCENES_DIR ITERATIONS [SEED]
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <random>
#include <sstream>
#include <string>
#include <vector>

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size);
extern long fuzz_parsed, fuzz_planned, fuzz_built;

namespace {

const std::vector<std::string> values{"0",     "-1",  "1e308", "-1e308", "1e-308", "5e-324", "nan",  "inf",
                                      "-inf",  "1.5", "2",     "3",      "2147483648", "9223372036854775807",
                                      "1e9",   "1e-9", "0.0005", "\"\"",  "\"total\"", "true", "[1, 2]",
                                      "{a = 1}", "\"x/y\"", "1979-05-27"};
const std::vector<std::string> keys{
    "scene.kind", "scene.name", "scene.dimension", "scene.end_time", "discretization.spacing",
    "discretization.kernel", "discretization.h_over_dx", "discretization.cfl", "discretization.dt",
    "material.model", "material.density", "material.shear_modulus", "material.bulk_modulus",
    "formulation.kind", "formulation.update_every", "formulation.eta", "formulation.h_scale", "output.every",
    "output.frames", "cylinder.radius", "cylinder.length", "cylinder.velocity", "cylinder.fixed_layers",
    "ring.outer_radius", "ring.inner_radius", "ring.velocity", "ring.gap", "punch.width", "punch.height",
    "punch.half_width", "punch.corner_radius", "punch.speed", "punch.stroke", "plate.length",
    "plate.thickness", "plate.clamp_length", "plate.vf", "bogus.key", "scene", ".x", "a.b.c"};

std::string mutate(std::string s, std::mt19937_64& rng) {
    auto pick = [&](std::size_t n) { return std::uniform_int_distribution<std::size_t>(0, n - 1)(rng); };
    const int edits = 1 + static_cast<int>(pick(2));
    for (int e = 0; e < edits; ++e) {
        switch (pick(8)) {
        case 0:  // flip a byte
            if (!s.empty()) s[pick(s.size())] = static_cast<char>(pick(256));
            break;
        case 1:  // delete a run of bytes
            if (!s.empty()) {
                const std::size_t at = pick(s.size());
                s.erase(at, pick(16) + 1);
            }
            break;
        case 2:  // insert a structural character
            s.insert(s.begin() + static_cast<std::ptrdiff_t>(s.empty() ? 0 : pick(s.size())), "=[]\".#\n{},'\\"[pick(13)]);
            break;
        case 3: {  // replace the value of a random "key = value" line with an extreme one
            std::size_t eq = s.find('=', s.empty() ? 0 : pick(s.size()));
            if (eq == std::string::npos) eq = s.find('=');
            if (eq != std::string::npos) {
                const std::size_t end = s.find('\n', eq);
                s.replace(eq + 1, (end == std::string::npos ? s.size() : end) - eq - 1, " " + values[pick(values.size())]);
            }
            break;
        }
        case 4:  // an override line
            s += "\n#set " + keys[pick(keys.size())] + "=" + values[pick(values.size())] + "\n";
            break;
        case 5: {  // duplicate a line (duplicate keys, tables)
            const std::size_t a = s.rfind('\n', s.empty() ? 0 : pick(s.size()));
            const std::size_t start = a == std::string::npos ? 0 : a + 1;
            const std::size_t end = s.find('\n', start);
            const std::string line = s.substr(start, end == std::string::npos ? std::string::npos : end - start);
            s.append(1, '\n').append(line).append(1, '\n');
            break;
        }
        case 6:  // truncate
            s.resize(pick(s.size() + 1));
            break;
        default:  // a small spacing, to reach the builders with many particles refused or built
            s += "\n#set discretization.spacing=" + values[pick(values.size())] + "\n";
            break;
        }
    }
    return s;
}

}  // namespace

int main(int argc, char** argv) {
    if (argc < 3) {
        std::fprintf(stderr, "usage: fuzz_driver SCENES_DIR ITERATIONS [SEED]\n");
        return 2;
    }
    std::vector<std::string> seeds;
    for (const auto& e : std::filesystem::directory_iterator(argv[1]))
        if (e.path().extension() == ".toml") {
            std::ifstream in(e.path());
            std::ostringstream s;
            s << in.rdbuf();
            seeds.push_back(s.str());
        }
    if (seeds.empty()) {
        std::fprintf(stderr, "fuzz_driver: no .toml files in %s\n", argv[1]);
        return 2;
    }
    const long n = std::atol(argv[2]);
    std::mt19937_64 rng(argc > 3 ? std::strtoull(argv[3], nullptr, 10) : 1);
    for (const auto& s : seeds)  // the seeds themselves first
        LLVMFuzzerTestOneInput(reinterpret_cast<const std::uint8_t*>(s.data()), s.size());
    for (long k = 0; k < n; ++k) {
        const std::string input = mutate(seeds[k % seeds.size()], rng);
        LLVMFuzzerTestOneInput(reinterpret_cast<const std::uint8_t*>(input.data()), input.size());
    }
    std::printf("fuzz_driver: %zu seeds and %ld mutated inputs (seed %s), no crash: %ld parsed, %ld accepted by "
                "plan_run, %ld bodies built\n",
                seeds.size(), n, argc > 3 ? argv[3] : "1", fuzz_parsed, fuzz_planned, fuzz_built);
    // Mutations that never get past the parser would not test much.
    if (n >= 1000 && (fuzz_planned < n / 100 || fuzz_built < n / 200)) {
        std::fprintf(stderr, "fuzz_driver: too few inputs reached plan_run or the builders\n");
        return 1;
    }
    return 0;
}
