// The C APIs' one mapping of C++ exceptions to status codes and messages (ulsph.h's codes, as the
// command line's exit codes): ulsph_c.cpp and ulsph_c_mpi.cpp both use it. Internal, not installed.
#pragma once

#include "ulsph/output.hpp"
#include "ulsph/scene.hpp"
#include "ulsph/solver.hpp"

#include <exception>
#include <filesystem>
#include <new>
#include <stdexcept>
#include <string>

namespace ulsph::capi {

struct Failure {
    int status = 0;
    std::string message;  ///< without the function's name
};

/// The status and message of the exception in flight; call it inside a catch block. Never throws
/// (without memory for the message, the message stays empty).
inline Failure current_failure() noexcept {
    auto make = [](int status, const char* prefix, const char* what) noexcept {
        Failure f;
        f.status = status;
        try {
            f.message = std::string(prefix) + what;
        } catch (...) {
        }
        return f;
    };
    try {
        throw;
    } catch (const SimulationFailure& e) {
        return make(3, "", e.what());
    } catch (const SceneError& e) {
        return make(2, "", e.what());
    } catch (const std::invalid_argument& e) {  // SettingError, a bad body or argument
        return make(2, "", e.what());
    } catch (const std::bad_alloc&) {
        return make(4, "", "out of memory (lower the resolution: raise discretization.spacing)");
    } catch (const OutputError& e) {
        return make(4, "output error: ", e.what());
    } catch (const std::filesystem::filesystem_error& e) {
        return make(4, "output error: ", e.what());
    } catch (const std::logic_error& e) {  // a host stage reading a field nothing provides
        return make(2, "", e.what());
    } catch (const std::exception& e) {
        return make(1, "internal error: ", e.what());
    } catch (...) {
        return make(1, "internal error: ", "an unknown exception");
    }
}

/// Runs body; what it throws becomes a Failure (status 0: it returned).
template <class Body>
Failure attempt(Body&& body) noexcept {
    try {
        body();
        return {};
    } catch (...) {
        return current_failure();
    }
}

[[noreturn]] inline void bad_argument(const std::string& what) { throw std::invalid_argument(what); }

inline void require(const void* p, const char* name) {
    if (!p) bad_argument(std::string(name) + " is NULL");
}

/// The checks of a create call's common arguments (ulsph_create, ulsph_mpi_create): dim 2 or 3, at
/// least one particle (`where`: "" or " on every rank"), x, volume and options given, threads 0 or
/// a count.
inline void check_create(int dim, long n, const void* x, const void* volume, const char* options, int threads,
                         const char* where = "") {
    if (dim != 2 && dim != 3) bad_argument("dim is " + std::to_string(dim) + " (expected 2 or 3)");
    if (n < 1) bad_argument("n is " + std::to_string(n) + " (expected at least one particle" + where + ")");
    require(x, "x");
    require(volume, "volume");
    require(options, "options");
    if (threads < 0) bad_argument("threads is " + std::to_string(threads) + " (expected 0: all, or a count)");
}

inline std::size_t count_of(long n, int per_particle) {
    return static_cast<std::size_t>(n) * static_cast<std::size_t>(per_particle);
}

// The last failure on the calling thread. Each C library is one translation unit including this
// header once, so each has its own (ulsph_last_error, ulsph_mpi_last_error).
namespace {

thread_local std::string last_error;
thread_local int last_status = 0;

/// Records a failure of `function`; never throws (without memory for the message, it stays empty).
[[maybe_unused]] int fail(const char* function, const Failure& f) noexcept {
    last_status = f.status;
    try {
        last_error = std::string(function) + ": " + f.message;
    } catch (...) {
        last_error.clear();
    }
    return f.status;
}

/// Runs body, mapping what it throws to a status code (docs/running.md, "Exit codes", as the CLI does).
template <class Body>
int guarded(const char* function, Body&& body) noexcept {
    const Failure f = attempt(std::forward<Body>(body));
    return f.status == 0 ? 0 : fail(function, f);
}

}  // namespace

}  // namespace ulsph::capi
