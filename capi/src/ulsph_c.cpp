// The C API (ulsph/ulsph.h) over the C++ one: every call catches everything, maps it to a status
// code with the C++ message kept as this thread's last error, and nothing throws across.
#include "ulsph/ulsph.h"

#include "status.hpp"

#include "ulsph/output.hpp"
#include "ulsph/runner.hpp"
#include "ulsph/scene.hpp"
#include "ulsph/solver.hpp"

#include <cmath>
#include <filesystem>
#include <limits>
#include <memory>
#include <new>
#include <string>
#include <variant>
#include <vector>

struct ulsph_solver {
    std::variant<std::unique_ptr<ulsph::Solver<2>>, std::unique_ptr<ulsph::Solver<3>>> solver;
    std::string stages;  ///< ulsph_stage_list's text
};

namespace {

using ulsph::capi::fail;
using ulsph::capi::guarded;
using ulsph::capi::last_error;
using ulsph::capi::last_status;
using ulsph::capi::bad_argument;
using ulsph::capi::count_of;
using ulsph::capi::require;

/// Calls f with the solver of either dimension.
template <class F>
decltype(auto) visit(const ulsph_solver* s, F&& f) {
    require(s, "the solver");
    return std::visit([&](auto& p) -> decltype(auto) { return f(*p); }, s->solver);
}

template <int D>
ulsph_solver* make(std::unique_ptr<ulsph::Solver<D>> solver) {
    auto* s = new ulsph_solver;
    s->solver = std::move(solver);
    return s;
}

}  // namespace

extern "C" {

ulsph_solver* ulsph_create_from_scene(const char* path, const char* const* overrides, int n_overrides, int threads) {
    ulsph_solver* out = nullptr;
    guarded("ulsph_create_from_scene", [&] {
        require(path, "path");
        if (n_overrides < 0) bad_argument("n_overrides is " + std::to_string(n_overrides) + " (expected 0 or more)");
        if (n_overrides > 0) require(overrides, "overrides");
        if (threads < 0) bad_argument("threads is " + std::to_string(threads) + " (expected 0: all, or a count)");
        std::vector<ulsph::Override> o;
        for (int k = 0; k < n_overrides; ++k) {
            require(overrides[k], "an override");
            o.push_back(ulsph::parse_override(overrides[k]));
        }
        const ulsph::SceneConfig c = ulsph::load_scene(path, o);
        // The command line's refusals, except the wall-time limit: the host decides how far it steps.
        ulsph::RunLimits limits;
        limits.threads = threads;
        limits.max_wall_hours = std::numeric_limits<double>::infinity();
        ulsph::RunEstimate estimate;
        if (c.dimension == 2)
            out = make<2>(std::make_unique<ulsph::Solver<2>>(ulsph::prepare_scene<2>(c, limits, estimate).body,
                                                             c.settings, threads));
        else
            out = make<3>(std::make_unique<ulsph::Solver<3>>(ulsph::prepare_scene<3>(c, limits, estimate).body,
                                                             c.settings, threads));
    });
    return out;
}

ulsph_solver* ulsph_create(int dim, long n, const double* x, const double* v, const double* volume,
                           const char* options, int threads) {
    ulsph_solver* out = nullptr;
    guarded("ulsph_create", [&] {
        ulsph::capi::check_create(dim, n, x, volume, options, threads);
        const ulsph::Settings settings = ulsph::parse_settings(options, "options");
        const std::span<const double> xs(x, count_of(n, dim)), vols(volume, count_of(n, 1));
        const std::span<const double> vs = v ? std::span<const double>(v, count_of(n, dim)) : std::span<const double>();
        if (dim == 2)
            out = make<2>(std::make_unique<ulsph::Solver<2>>(ulsph::Body<2>::from_arrays(xs, vols, vs), settings, threads));
        else
            out = make<3>(std::make_unique<ulsph::Solver<3>>(ulsph::Body<3>::from_arrays(xs, vols, vs), settings, threads));
    });
    return out;
}

const char* ulsph_last_error(void) { return last_error.c_str(); }
int ulsph_last_status(void) { return last_status; }

int ulsph_fix(ulsph_solver* s, const long* ids, long count) {
    return guarded("ulsph_fix", [&] {
        if (count < 0) bad_argument("count is " + std::to_string(count) + " (expected 0 or more)");
        if (count > 0) require(ids, "ids");
        const std::vector<ulsph::Index> list(ids, ids + count);
        visit(s, [&](auto& sv) { sv.fix(list); });
    });
}

int ulsph_set_external_force(ulsph_solver* s, const double* f) {
    return guarded("ulsph_set_external_force", [&] {
        require(f, "f");
        visit(s, [&](auto& sv) {
            constexpr int D = std::remove_reference_t<decltype(sv)>::dimension;
            sv.set_external_force(std::span<const double>(f, count_of(static_cast<long>(sv.size()), D)));
        });
    });
}

int ulsph_set_dt(ulsph_solver* s, double dt) {
    return guarded("ulsph_set_dt", [&] { visit(s, [&](auto& sv) { sv.set_time_step(dt); }); });
}

int ulsph_step(ulsph_solver* s, long steps) {
    return guarded("ulsph_step", [&] {
        if (steps < 0) bad_argument("steps is " + std::to_string(steps) + " (expected 0 or more)");
        visit(s, [&](auto& sv) { sv.advance(steps); });
    });
}

int ulsph_advance_to(ulsph_solver* s, double time) {
    return guarded("ulsph_advance_to", [&] { visit(s, [&](auto& sv) { sv.advance_to(time); }); });
}

double ulsph_time(const ulsph_solver* s) {
    double t = std::numeric_limits<double>::quiet_NaN();
    guarded("ulsph_time", [&] { t = visit(s, [](auto& sv) { return sv.time(); }); });
    return t;
}

double ulsph_dt(const ulsph_solver* s) {
    double dt = std::numeric_limits<double>::quiet_NaN();
    guarded("ulsph_dt", [&] { dt = visit(s, [](auto& sv) { return sv.dt(); }); });
    return dt;
}

long ulsph_count(const ulsph_solver* s) {
    long n = -1;
    guarded("ulsph_count", [&] { n = visit(s, [](auto& sv) { return static_cast<long>(sv.size()); }); });
    return n;
}

int ulsph_dimension(const ulsph_solver* s) {
    int d = 0;
    guarded("ulsph_dimension", [&] {
        d = visit(s, [](auto& sv) { return std::remove_reference_t<decltype(sv)>::dimension; });
    });
    return d;
}

int ulsph_read(const ulsph_solver* s, const char* name, double* out, long count) {
    return guarded("ulsph_read", [&] {
        require(name, "name");
        require(out, "out");
        const ulsph::Quantity q = ulsph::quantity_from_name(name);
        // The handle is const for the host: reading evaluates first, a cache it does not see.
        visit(s, [&](auto& sv) {
            constexpr int D = std::remove_reference_t<decltype(sv)>::dimension;
            const std::size_t need = count_of(static_cast<long>(sv.size()), ulsph::quantity_components(q, D));
            if (count < 0 || static_cast<std::size_t>(count) < need)
                bad_argument(std::string("\"") + name + "\" needs " + std::to_string(need) + " values (" +
                             std::to_string(sv.size()) + " particles, " +
                             std::to_string(ulsph::quantity_components(q, D)) + " each), got count = " +
                             std::to_string(count));
            sv.read(q, std::span<double>(out, need));
        });
    });
}

int ulsph_energies(const ulsph_solver* s, double* kinetic, double* strain) {
    return guarded("ulsph_energies", [&] {
        require(kinetic, "kinetic");
        require(strain, "strain");
        visit(s, [&](auto& sv) {
            sv.evaluate();
            const ulsph::Energies e = sv.energies();
            *kinetic = e.kinetic;
            *strain = e.strain;
        });
    });
}

const char* ulsph_stage_list(const ulsph_solver* s) {
    const char* out = nullptr;
    guarded("ulsph_stage_list", [&] {
        std::string list;
        for (const auto& n : visit(s, [](auto& sv) { return sv.stage_names(); })) list += (list.empty() ? "" : ",") + n;
        auto* mut = const_cast<ulsph_solver*>(s);
        mut->stages = list;
        out = mut->stages.c_str();
    });
    return out;
}

double ulsph_bytes_per_particle(const ulsph_solver* s) {
    double b = std::numeric_limits<double>::quiet_NaN();
    guarded("ulsph_bytes_per_particle", [&] { b = visit(s, [](auto& sv) { return sv.bytes_per_particle(); }); });
    return b;
}

void ulsph_destroy(ulsph_solver* s) { delete s; }

}  // extern "C"
