// Scene files: valid scenes load; malformed ones get errors naming the file, the key and what
// was expected.
#include "ulsph/scene.hpp"

#include <doctest/doctest.h>

#include <string>

using namespace ulsph;

namespace {

const std::string valid = R"(
[scene]
kind = "bending_cylinder"
end_time = 0.5
[discretization]
spacing = 0.05
[material]
shear_modulus = 0.3571e6
bulk_modulus = 1.67e6
)";

/// The SceneError message for text (with overrides), or "" if it loads.
std::string error_of(const std::string& text, std::vector<Override> overrides = {}) {
    try {
        parse_scene(text, "bad_scene.toml", overrides);
    } catch (const SceneError& e) {
        return e.what();
    }
    return "";
}

bool has(const std::string& msg, const std::string& part) { return msg.find(part) != std::string::npos; }

}  // namespace

TEST_CASE("a minimal scene loads with the documented defaults") {
    const SceneConfig c = parse_scene(valid, "ok.toml");
    CHECK(c.name == "ok");
    CHECK(c.dimension == 3);
    CHECK(c.settings.spacing == 0.05);
    CHECK(c.settings.h_over_dx == 1.3);
    CHECK(c.settings.cfl == 0.3);
    CHECK(!c.settings.dt.has_value());
    CHECK(c.settings.formulation == Formulation::Total);
    CHECK(c.settings.update_every == 3);
    CHECK(c.settings.eta == 1.5);
    CHECK(c.settings.h_scale == 1.0);
    CHECK(c.settings.material.density == 1000.0);
    CHECK(c.output_every == doctest::Approx(0.005));
    CHECK(c.param("radius") == 0.32);
}

TEST_CASE("the shipped bending cylinder scene loads with the paper's set-up") {
    const SceneConfig c = load_scene(ULSPH_SOURCE_DIR "/scenes/bending_cylinder.toml");
    CHECK(c.param("radius") == 0.32);
    CHECK(c.param("length") == 3.24);
    CHECK(c.param("velocity") == 1.88);
    CHECK(c.settings.material.shear_modulus == 0.3571e6);
    CHECK(c.settings.material.bulk_modulus == 1.67e6);
    CHECK(c.settings.material.density == 1000.0);
    CHECK(c.end_time == 2.0);
}

TEST_CASE("--set overrides scalar keys, adds optional ones, and types its values") {
    const SceneConfig c = parse_scene(valid, "ok.toml",
                                      {{"discretization.spacing", "0.1"},
                                       {"discretization.dt", "1e-4"},
                                       {"formulation.kind", "total"},
                                       {"material.density", "1200"},
                                       {"output.frames", "false"}});
    CHECK(c.settings.spacing == 0.1);
    CHECK(c.settings.dt.value() == 1e-4);
    CHECK(c.settings.material.density == 1200.0);
    CHECK(!c.write_frames);
}

TEST_CASE("unknown keys and sections are named with the known alternatives") {
    std::string e = error_of(valid + "densty = 5\n");  // lands in [material]
    CHECK(has(e, "bad_scene.toml"));
    CHECK(has(e, "material.densty"));
    CHECK(has(e, "unknown key"));
    CHECK(has(e, "density"));
    e = error_of(valid + "[materal]\ndensity = 1000.0\n");
    CHECK(has(e, "'materal'"));
    CHECK(has(e, "unknown section"));
    e = error_of(valid, {{"material.colour", "3"}});
    CHECK(has(e, "material.colour"));
    CHECK(has(e, "(from --set)"));
}

TEST_CASE("wrong types and values say what was expected") {
    std::string e = error_of(valid + "density = \"heavy\"\n");
    CHECK(has(e, "bad_scene.toml: key 'material.density': expected a positive number, got the string \"heavy\""));
    e = error_of(valid, {{"discretization.spacing", "-0.01"}});
    CHECK(has(e, "discretization.spacing"));
    CHECK(has(e, "expected a positive number"));
    e = error_of(valid, {{"formulation.kind", "lagrange"}});
    CHECK(has(e, "formulation.kind"));
    CHECK(has(e, "expected one of \"total\", \"updated\", \"stabilized\""));
    e = error_of(valid, {{"formulation.update_every", "2.5"}});
    CHECK(has(e, "formulation.update_every"));
    CHECK(has(e, "expected an integer"));
    e = error_of(valid, {{"cylinder.fixed_layers", "1.5"}});  // a count: no rounding
    CHECK(has(e, "key 'cylinder.fixed_layers' (from --set): expected an integer from 1 to 1000000, got the number 1.5"));
    CHECK(parse_scene(valid, "ok.toml", {{"cylinder.fixed_layers", "3"}}).param("fixed_layers") == 3.0);
    e = error_of(valid, {{"output.frames", "3"}});
    CHECK(has(e, "expected true or false"));
    e = error_of(valid, {{"scene.dimension", "2"}});
    CHECK(has(e, "scene.dimension"));
    CHECK(has(e, "3-D"));
    e = error_of(valid, {{"discretization.cfl", "1.5"}});
    CHECK(has(e, "discretization.cfl"));
    e = error_of(valid, {{"discretization.kernel", "gaussian"}});
    CHECK(has(e, "\"cubic_spline\", \"wendland_c2\""));
}

TEST_CASE("missing required keys are named") {
    const std::string no_spacing = R"(
[scene]
kind = "bending_cylinder"
end_time = 0.5
[material]
shear_modulus = 1e6
bulk_modulus = 2e6
)";
    std::string e = error_of(no_spacing);
    CHECK(has(e, "discretization.spacing"));
    CHECK(has(e, "required"));
    e = error_of("[scene]\nend_time = 1.0\n");
    CHECK(has(e, "scene.kind"));
    CHECK(has(e, "required"));
}

TEST_CASE("syntax errors give the file, line and column") {
    const std::string e = error_of("[scene]\nkind = \"bending_cylinder\"\nend_time = = 2\n");
    CHECK(has(e, "bad_scene.toml:3:"));
    CHECK(has(e, "TOML syntax error"));
}

TEST_CASE("malformed --set arguments and unreadable files are clear errors") {
    CHECK_THROWS_WITH_AS(parse_override("spacing"), doctest::Contains("expected section.key=value"), SceneError);
    CHECK_THROWS_WITH_AS(parse_override("a.b.c=1"), doctest::Contains("one dot"), SceneError);
    const std::string e = error_of(valid, {{"cylinder.radius", "[1, 2]"}});
    CHECK(has(e, "scalar"));
    CHECK_THROWS_WITH_AS(load_scene("/nonexistent/scene.toml"), doctest::Contains("/nonexistent/scene.toml: cannot read"),
                         SceneError);
}
