// Fuzz target of the scene loader: any bytes, read as a scene file whose "#set section.key=value"
// lines (TOML comments) are also --set overrides. A SceneError is the expected answer to bad
// input; any other exception, a crash or undefined behaviour is a bug. Valid scenes also go
// through plan_run and, when the engine is linked (ULSPH_FUZZ_WITH_ENGINE) and they are small,
// build their body. Built for libFuzzer (clang -fsanitize=fuzzer) and for fuzz_driver.cpp.
#include "ulsph/plan.hpp"
#include "ulsph/scene.hpp"
#ifdef ULSPH_FUZZ_WITH_ENGINE
#include "ulsph/scenes.hpp"
#endif

#include <cstddef>
#include <cstdint>
#include <sstream>
#include <string>
#include <vector>

/// Inputs that parsed, that plan_run accepted, and whose body was built (fuzz_driver reports them).
long fuzz_parsed = 0, fuzz_planned = 0, fuzz_built = 0;

namespace {

void build(const ulsph::SceneConfig& c) {
#ifdef ULSPH_FUZZ_WITH_ENGINE
    try {
        if (c.dimension == 2) ulsph::build_scene<2>(c).body.validate();
        else ulsph::build_scene<3>(c).body.validate();
        ++fuzz_built;
    } catch (const ulsph::SceneError&) {
    }
#else
    (void)c;
#endif
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
    const std::string text(reinterpret_cast<const char*>(data), size);
    std::vector<ulsph::Override> overrides;
    std::istringstream lines(text);
    try {
        for (std::string line; std::getline(lines, line);)
            if (line.rfind("#set ", 0) == 0) overrides.push_back(ulsph::parse_override(line.substr(5)));
        const ulsph::SceneConfig c = ulsph::parse_scene(text, "fuzz.toml", overrides);
        ++fuzz_parsed;
        ulsph::RunLimits limits;
        limits.max_memory_bytes = 1e9;
        limits.threads = 1;
        const ulsph::RunEstimate e = ulsph::plan_run(c, limits);
        ++fuzz_planned;
        if (e.particles <= 4000) build(c);
    } catch (const ulsph::SceneError&) {
    }
    return 0;
}
