// The C API of the distributed engine (ulsph/ulsph_mpi.h) over comm::DistributedSolver::from_parts.
// Every collective call first checks its arguments on each rank, then the ranks agree (one
// allgather of each rank's status, message and arguments): a call refused anywhere is refused
// everywhere with the lowest refusing rank's message, so no rank is left waiting in the engine's
// collectives. Then the engine runs, whose failures every rank raises alike (distributed.hpp).
#include "ulsph/ulsph_mpi.h"

#include "status.hpp"

#include "ulsph/comm/distributed.hpp"
#include "ulsph/scene.hpp"

#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <limits>
#include <memory>
#include <span>
#include <string>
#include <variant>
#include <vector>

using ulsph::capi::bad_argument;
using ulsph::capi::count_of;
using ulsph::capi::Failure;
using ulsph::capi::require;
using ulsph::Index;

struct ulsph_mpi_solver {
    MPI_Comm comm = MPI_COMM_NULL;  ///< the solver's own duplicate of the host's communicator
    std::variant<std::unique_ptr<ulsph::comm::DistributedSolver<2>>, std::unique_ptr<ulsph::comm::DistributedSolver<3>>>
        solver;
    long count = 0;                 ///< this rank's particles
    long total = 0;                 ///< every rank's
};

namespace {

using ulsph::capi::fail;
using ulsph::capi::guarded;
using ulsph::capi::last_error;
using ulsph::capi::last_status;

void append_int(std::string& out, std::int32_t v) { out.append(reinterpret_cast<const char*>(&v), sizeof v); }

std::int32_t read_int(const std::vector<char>& in, std::size_t& at) {
    std::int32_t v = 0;
    std::memcpy(&v, in.data() + at, sizeof v);
    at += sizeof v;
    return v;
}

/// Collective: every rank's outcome of its own checks (`local`) and the arguments that must be the
/// same on every rank (`args`, a readable text). Returns the lowest refusing rank's failure, named
/// "rank r of R: ...", on every rank; else a status 2 naming the first rank whose arguments differ
/// from rank 0's; else success.
Failure agree(MPI_Comm comm, const Failure& local, const std::string& args) {
    std::string mine;
    append_int(mine, local.status);
    append_int(mine, static_cast<std::int32_t>(local.message.size()));
    append_int(mine, static_cast<std::int32_t>(args.size()));
    mine += local.message;
    mine += args;
    const std::vector<char> all = ulsph::comm::Communicator(comm).allgather_bytes(mine.data(), mine.size());
    struct Vote {
        int status;
        std::string message, args;
    };
    std::vector<Vote> votes;
    for (std::size_t at = 0; at < all.size();) {
        Vote v;
        v.status = read_int(all, at);
        const auto nm = static_cast<std::size_t>(read_int(all, at)), na = static_cast<std::size_t>(read_int(all, at));
        v.message.assign(all.data() + at, nm);
        v.args.assign(all.data() + at + nm, na);
        at += nm + na;
        votes.push_back(std::move(v));
    }
    const std::string of = " of " + std::to_string(votes.size());
    for (std::size_t r = 0; r < votes.size(); ++r)
        if (votes[r].status != 0) return {votes[r].status, "rank " + std::to_string(r) + of + ": " + votes[r].message};
    for (std::size_t r = 1; r < votes.size(); ++r)
        if (votes[r].args != votes[0].args)
            return {2, "the ranks disagree: rank 0 passed " + votes[0].args + ", rank " + std::to_string(r) + " passed " +
                           votes[r].args + " (every rank passes the same)"};
    return {};
}

/// A collective call: `check` on this rank, agreement on it and on `args`, then `run` on every rank.
template <class Check, class Run>
int collective(const char* function, const ulsph_mpi_solver* s, const std::string& args, Check&& check, Run&& run) noexcept {
    if (!s) return fail(function, {2, "the solver is NULL"});
    Failure f;
    try {
        f = agree(s->comm, ulsph::capi::attempt(std::forward<Check>(check)), args);
    } catch (...) {
        f = ulsph::capi::current_failure();
    }
    if (f.status != 0) return fail(function, f);
    return guarded(function, std::forward<Run>(run));
}

template <class F>
decltype(auto) visit(const ulsph_mpi_solver* s, F&& f) {
    return std::visit([&](auto& p) -> decltype(auto) { return f(*p); }, s->solver);
}

/// FNV-1a: the options text's fingerprint, compared between ranks.
std::uint64_t fingerprint(const char* text) {
    std::uint64_t h = 1469598103934665603ull;
    for (const char* c = text; *c; ++c) h = (h ^ static_cast<unsigned char>(*c)) * 1099511628211ull;
    return h;
}

template <class T>
struct dimension_of;
template <int D>
struct dimension_of<ulsph::comm::DistributedSolver<D>> {
    static constexpr int value = D;
};

/// This rank's particles as a body, checked (Body::validate) before the ranks agree: from_parts
/// would refuse them on this rank alone, after the others have entered its collectives.
template <int D>
ulsph::Body<D> body_of(long n, const double* x, const double* v, const double* volume, const long* fixed, long n_fixed) {
    const std::span<const double> xs(x, count_of(n, D)), vols(volume, count_of(n, 1));
    const std::span<const double> vs = v ? std::span<const double>(v, count_of(n, D)) : std::span<const double>();
    ulsph::Body<D> mine = ulsph::Body<D>::from_arrays(xs, vols, vs);
    mine.fixed.assign(fixed, fixed + n_fixed);
    mine.validate();
    return mine;
}

template <int D>
void build(ulsph_mpi_solver& s, const ulsph::Body<D>& mine, const ulsph::Settings& settings, int threads) {
    const long n = static_cast<long>(mine.size());
    const ulsph::comm::Communicator comm(s.comm);
    auto solver = ulsph::comm::DistributedSolver<D>::from_parts(mine, settings, comm, threads);
    const std::vector<char> counts = comm.allgather_bytes(&n, sizeof n);
    long total = 0;
    for (int r = 0; r < comm.size(); ++r) {
        long c = 0;
        std::memcpy(&c, counts.data() + r * sizeof c, sizeof c);
        total += c;
    }
    s.count = n;
    s.total = total;
    s.solver = std::move(solver);
}

}  // namespace

extern "C" {

ulsph_mpi_solver* ulsph_mpi_create(MPI_Fint comm, int dim, long n, const double* x, const double* v,
                                   const double* volume, const long* fixed, long n_fixed, const char* options,
                                   int threads) {
    const char* const function = "ulsph_mpi_create";
    // Without MPI or a communicator the ranks cannot agree: these fail at once, on this rank.
    int initialized = 0, finalized = 0;
    MPI_Initialized(&initialized);
    MPI_Finalized(&finalized);
    if (!initialized || finalized) {
        fail(function, {2, finalized ? "MPI is finalized already (destroy the solvers before MPI_Finalize)"
                                     : "MPI is not initialized (the host calls MPI_Init or MPI_Init_thread first)"});
        return nullptr;
    }
    const MPI_Comm host = MPI_Comm_f2c(comm);
    if (host == MPI_COMM_NULL || host == nullptr) {
        fail(function, {2, "comm (" + std::to_string(comm) + ") is not a communicator's handle: pass MPI_Comm_c2f(comm) "
                           "in C, the integer handle in Fortran, comm.py2f() in mpi4py"});
        return nullptr;
    }
    auto s = std::make_unique<ulsph_mpi_solver>();
    if (const int code = MPI_Comm_dup(host, &s->comm); code != MPI_SUCCESS) {
        fail(function, {2, "comm: MPI_Comm_dup failed: " + ulsph::comm::error_string(code)});
        return nullptr;
    }
    ulsph::Settings settings;
    std::variant<std::monostate, ulsph::Body<2>, ulsph::Body<3>> body;
    const Failure local = ulsph::capi::attempt([&] {
        ulsph::capi::check_create(dim, n, x, volume, options, threads, " on every rank");
        if (n_fixed < 0) bad_argument("n_fixed is " + std::to_string(n_fixed) + " (expected 0 or more)");
        if (n_fixed > 0) require(fixed, "fixed");
        settings = ulsph::parse_settings(options, "options");
        if (dim == 2)
            body = body_of<2>(n, x, v, volume, fixed, n_fixed);
        else
            body = body_of<3>(n, x, v, volume, fixed, n_fixed);
    });
    char args[160];
    std::snprintf(args, sizeof args, "dim = %d, v %s, options with fingerprint %016llx", dim, v ? "given" : "NULL",
                  options ? static_cast<unsigned long long>(fingerprint(options)) : 0ull);
    Failure f;
    try {
        f = agree(s->comm, local, args);
    } catch (...) {
        f = ulsph::capi::current_failure();
    }
    if (f.status == 0)
        f = ulsph::capi::attempt([&] {
            if (dim == 2)
                build<2>(*s, std::get<ulsph::Body<2>>(body), settings, threads);
            else
                build<3>(*s, std::get<ulsph::Body<3>>(body), settings, threads);
        });
    if (f.status != 0) {
        fail(function, f);
        ulsph_mpi_destroy(s.release());
        return nullptr;
    }
    return s.release();
}

const char* ulsph_mpi_last_error(void) { return last_error.c_str(); }
int ulsph_mpi_last_status(void) { return last_status; }

int ulsph_mpi_set_external_force(ulsph_mpi_solver* s, const double* f) {
    return collective(
        "ulsph_mpi_set_external_force", s, "",
        [&] {
            require(f, "f");
            const int D = ulsph_mpi_dimension(s);
            for (std::size_t k = 0; k < count_of(s->count, D); ++k)
                if (!std::isfinite(f[k])) bad_argument("particle " + std::to_string(k / D) + " has a non-finite force");
        },
        [&] {
            visit(s, [&](auto& ds) {
                // The engine's partition is not the host's: every rank's forces, in rank order (the
                // whole body's order), then each local particle's by its whole-body index.
                constexpr int D = dimension_of<std::remove_cvref_t<decltype(ds)>>::value;
                const std::vector<char> bytes = ds.communicator().allgather_bytes(f, count_of(s->count, D) * sizeof(double));
                std::vector<double> whole(bytes.size() / sizeof(double));
                std::memcpy(whole.data(), bytes.data(), bytes.size());
                ulsph::Solver<D>& local = ds.local();
                const ulsph::State<D>& st = local.state();
                std::vector<double> forces(count_of(static_cast<long>(local.size()), D));
                for (std::size_t l = 0; l < st.original_id.size(); ++l)
                    for (int a = 0; a < D; ++a)
                        forces[l * D + static_cast<std::size_t>(a)] =
                            whole[static_cast<std::size_t>(st.original_id[l]) * D + static_cast<std::size_t>(a)];
                local.set_external_force(forces);
            });
        });
}

int ulsph_mpi_step(ulsph_mpi_solver* s, long steps) {
    return collective(
        "ulsph_mpi_step", s, "steps = " + std::to_string(steps),
        [&] {
            if (steps < 0) bad_argument("steps is " + std::to_string(steps) + " (expected 0 or more)");
        },
        [&] { visit(s, [&](auto& ds) { ds.advance(steps); }); });
}

int ulsph_mpi_advance_to(ulsph_mpi_solver* s, double time) {
    char args[64];
    std::snprintf(args, sizeof args, "time = %.17g", time);
    return collective(
        "ulsph_mpi_advance_to", s, args,
        [&] {
            if (!std::isfinite(time)) bad_argument("time is not finite");
        },
        [&] { visit(s, [&](auto& ds) { ds.local().advance_to(time); }); });
}

double ulsph_mpi_time(const ulsph_mpi_solver* s) {
    return s ? visit(s, [](auto& ds) { return ds.local().time(); }) : std::numeric_limits<double>::quiet_NaN();
}

double ulsph_mpi_dt(const ulsph_mpi_solver* s) {
    return s ? visit(s, [](auto& ds) { return ds.local().dt(); }) : std::numeric_limits<double>::quiet_NaN();
}

long ulsph_mpi_count(const ulsph_mpi_solver* s) { return s ? s->count : -1; }
long ulsph_mpi_total_count(const ulsph_mpi_solver* s) { return s ? s->total : -1; }

int ulsph_mpi_dimension(const ulsph_mpi_solver* s) {
    return s ? visit(s, [](auto& ds) { return dimension_of<std::remove_cvref_t<decltype(ds)>>::value; }) : 0;
}

int ulsph_mpi_read(const ulsph_mpi_solver* s, const char* name, double* out, long count) {
    ulsph::Quantity q{};
    return collective(
        "ulsph_mpi_read", s, std::string("name = \"") + (name ? name : "(NULL)") + "\"",
        [&] {
            require(name, "name");
            require(out, "out");
            q = ulsph::quantity_from_name(name);
            const int nc = ulsph::quantity_components(q, ulsph_mpi_dimension(s));
            const std::size_t need = count_of(s->count, nc);
            if (count < 0 || static_cast<std::size_t>(count) < need)
                bad_argument(std::string("\"") + name + "\" needs " + std::to_string(need) + " values (" +
                             std::to_string(s->count) + " particles on this rank, " + std::to_string(nc) +
                             " each), got count = " + std::to_string(count));
        },
        [&] {
            visit(s, [&](auto& ds) {
                const std::vector<double> mine = ds.read_mine(q);  // every rank's values gathered
                std::memcpy(out, mine.data(), mine.size() * sizeof(double));
            });
        });
}

int ulsph_mpi_energies(const ulsph_mpi_solver* s, double* kinetic, double* strain) {
    return collective(
        "ulsph_mpi_energies", s, "",
        [&] {
            require(kinetic, "kinetic");
            require(strain, "strain");
        },
        [&] {
            visit(s, [&](auto& ds) {
                ds.local().evaluate();
                const ulsph::Energies e = ds.energies();  // combined over the ranks in the one-process order
                *kinetic = e.kinetic;
                *strain = e.strain;
            });
        });
}

void ulsph_mpi_destroy(ulsph_mpi_solver* s) {
    if (!s) return;
    int finalized = 0;
    MPI_Finalized(&finalized);
    std::visit([](auto& p) { p.reset(); }, s->solver);
    if (s->comm != MPI_COMM_NULL && !finalized) MPI_Comm_free(&s->comm);
    delete s;
}

}  // extern "C"
