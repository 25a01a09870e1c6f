// Run under mpirun by ctest (tests/CMakeLists.txt, with a timeout): the C API of the distributed
// engine (ulsph/ulsph_mpi.h, libulsph_c_mpi.so) against the one-process C API (ulsph/ulsph.h,
// libulsph_c.so, its own copy of the engine): each rank passes its own slice of a 2-D block in its
// own (reversed) order, with its own fixed particles and external forces; positions, velocities
// and J of its particles and the energies must be bitwise one process's on the slices concatenated
// in rank order. Then the refusals: a wrong argument on one rank is refused on every rank, naming
// the rank and the argument; arguments that differ between ranks; the updated Lagrangian family;
// no communicator.
//
// Usage: c_api_mpi. Rank 0 prints one line per check and "c_api_mpi: R ranks, F failures".
#include "ulsph/ulsph.h"
#include "ulsph/ulsph_mpi.h"

#include <cmath>
#include <cstdio>
#include <cstring>
#include <string>
#include <vector>

namespace {

int failures = 0;
int rank = 0, ranks = 1;

void expect(bool ok, const std::string& what) {
    int mine = ok ? 1 : 0, all = 0;
    MPI_Allreduce(&mine, &all, 1, MPI_INT, MPI_MIN, MPI_COMM_WORLD);
    if (rank == 0) std::printf("%s: %s\n", all ? "ok  " : "FAIL", what.c_str());
    if (!all) ++failures;
}

bool contains(const char* text, const std::string& part) { return std::string(text).find(part) != std::string::npos; }

/// The last error text, the same on every rank.
bool same_everywhere(const std::string& text) {
    const int n = static_cast<int>(text.size());
    int lo = 0, hi = 0;
    MPI_Allreduce(&n, &lo, 1, MPI_INT, MPI_MIN, MPI_COMM_WORLD);
    MPI_Allreduce(&n, &hi, 1, MPI_INT, MPI_MAX, MPI_COMM_WORLD);
    if (lo != hi) return false;
    std::string root = text;
    MPI_Bcast(root.data(), n, MPI_CHAR, 0, MPI_COMM_WORLD);
    return root == text;
}

bool same_bits(const std::vector<double>& a, const std::vector<double>& b) {
    return a.size() == b.size() && std::memcmp(a.data(), b.data(), a.size() * sizeof(double)) == 0;
}

const char* const options_tl =
    "[discretization]\nspacing = 0.01\n[material]\nshear_modulus = 0.3571e6\nbulk_modulus = 1.67e6\n";

}  // namespace

int main(int argc, char** argv) {
    MPI_Init(&argc, &argv);
    MPI_Comm_rank(MPI_COMM_WORLD, &rank);
    MPI_Comm_size(MPI_COMM_WORLD, &ranks);
    const MPI_Fint world = MPI_Comm_c2f(MPI_COMM_WORLD);

    // The whole block, 48 x 20 particles (at least a chunk of 256 per rank), the base row fixed; the order the slices make: rank by
    // rank, each rank's slice of the lattice reversed.
    const int nx = 48, ny = 20, n = nx * ny;
    const double dx = 0.01;
    std::vector<int> order;  // lattice index of the concatenated body's particle k
    long my_begin = 0, my_end = 0;
    for (int r = 0; r < ranks; ++r) {
        const int b = r * n / ranks, e = (r + 1) * n / ranks;
        if (r == rank) my_begin = static_cast<long>(order.size()), my_end = my_begin + (e - b);
        for (int i = e - 1; i >= b; --i) order.push_back(i);
    }
    auto arrays = [&](long from, long to, std::vector<double>& x, std::vector<double>& v, std::vector<double>& vol,
                      std::vector<long>& fixed, std::vector<double>& f) {
        for (long k = from; k < to; ++k) {
            const int p = order[static_cast<std::size_t>(k)], i = p % nx, j = p / nx;
            x.insert(x.end(), {i * dx, j * dx});
            v.insert(v.end(), {0.0, 0.0});  // velocities given: a shear start
            v[v.size() - 2] = 0.05 * j * dx;
            vol.push_back(dx * dx);
            if (j == 0) fixed.push_back(k - from);
            f.insert(f.end(), {1e-3 * std::sin(3.0 * i), -0.1 * dx * dx});
        }
    };
    std::vector<double> wx, wv, wvol, wf, mx, mv, mvol, mf;
    std::vector<long> wfixed, mfixed;
    arrays(0, n, wx, wv, wvol, wfixed, wf);
    arrays(my_begin, my_end, mx, mv, mvol, mfixed, mf);
    const long mine = my_end - my_begin;

    ulsph_solver* one = ulsph_create(2, n, wx.data(), wv.data(), wvol.data(), options_tl, 1);
    ulsph_mpi_solver* many = ulsph_mpi_create(world, 2, mine, mx.data(), mv.data(), mvol.data(), mfixed.data(),
                                              static_cast<long>(mfixed.size()), options_tl, rank == 0 ? 2 : 1);
    expect(one && ulsph_fix(one, wfixed.data(), static_cast<long>(wfixed.size())) == 0, "the one-process solver is made");
    expect(many != nullptr, std::string("ulsph_mpi_create from each rank's own particles: ") + ulsph_mpi_last_error());
    if (one && many) {
        expect(ulsph_mpi_count(many) == mine && ulsph_mpi_total_count(many) == n && ulsph_mpi_dimension(many) == 2,
               "ulsph_mpi_count is this rank's particles, ulsph_mpi_total_count every rank's");
        int status = ulsph_set_external_force(one, wf.data());
        int mstatus = ulsph_mpi_set_external_force(many, mf.data());
        for (int round = 0; round < 3 && status == 0 && mstatus == 0; ++round) {
            status = ulsph_step(one, 10);
            mstatus = ulsph_mpi_step(many, 10);
        }
        if (status == 0) status = ulsph_advance_to(one, 40.5 * ulsph_dt(one));
        if (mstatus == 0) mstatus = ulsph_mpi_advance_to(many, 40.5 * ulsph_mpi_dt(many));
        expect(status == 0 && mstatus == 0, std::string("both step to the same time: ") + ulsph_mpi_last_error());
        expect(ulsph_time(one) == ulsph_mpi_time(many) && ulsph_dt(one) == ulsph_mpi_dt(many),
               "the clock and the time step are one process's");
        for (const char* name : {"position", "velocity", "J", "cauchy"}) {
            const int nc = std::strcmp(name, "J") == 0 ? 1 : std::strcmp(name, "cauchy") == 0 ? 4 : 2;
            std::vector<double> all(static_cast<std::size_t>(n * nc)), ours(static_cast<std::size_t>(mine * nc));
            const int a = ulsph_read(one, name, all.data(), n * nc);
            const int b = ulsph_mpi_read(many, name, ours.data(), mine * nc);
            const std::vector<double> slice(all.begin() + my_begin * nc, all.begin() + my_end * nc);
            expect(a == 0 && b == 0 && same_bits(slice, ours),
                   std::string(name) + " of each rank's own particles, in its order, is bitwise one process's");
        }
        double k1 = 0, s1 = 0, k2 = 0, s2 = 0;
        const int a = ulsph_energies(one, &k1, &s1), b = ulsph_mpi_energies(many, &k2, &s2);
        expect(a == 0 && b == 0 && k1 == k2 && s1 == s2 && k1 > 0 && s1 > 0,
               "the energies are bitwise one process's, on every rank");

        // Refusals on a working solver: every rank returns the same status and message.
        std::vector<double> small(2);
        const int r1 = ulsph_mpi_read(many, "position", small.data(), rank == ranks - 1 ? 1 : 2 * mine);
        expect(r1 == 2 && contains(ulsph_mpi_last_error(), "ulsph_mpi_read: rank " + std::to_string(ranks - 1) + " of " +
                                                               std::to_string(ranks) + ": \"position\" needs") &&
                   same_everywhere(ulsph_mpi_last_error()),
               std::string("a count too small on the last rank is refused on every rank naming it: ") + ulsph_mpi_last_error());
        const int r2 = ulsph_mpi_step(many, rank == 0 ? 5 : 6);
        expect(ranks == 1 || (r2 == 2 && contains(ulsph_mpi_last_error(), "the ranks disagree: rank 0 passed steps = 5") &&
                              same_everywhere(ulsph_mpi_last_error())),
               std::string("steps that differ between ranks are refused on every rank: ") + ulsph_mpi_last_error());
        const int r3 = ulsph_mpi_read(many, "pressure", small.data(), 2);
        expect(r3 == 2 && contains(ulsph_mpi_last_error(), "pressure") && same_everywhere(ulsph_mpi_last_error()),
               std::string("an unknown quantity is refused: ") + ulsph_mpi_last_error());
        const double t = ulsph_mpi_time(many);
        expect(ulsph_mpi_step(many, 1) == 0 && ulsph_mpi_time(many) > t, "after the refusals the solver still steps");
    }
    ulsph_destroy(one);
    ulsph_mpi_destroy(many);

    // The stabilized updated Lagrangian, updated every 3 steps (each update re-partitions the
    // ranks), with the fixed base row and the external forces: the same bits.
    {
        const std::string opts = std::string(options_tl) + "[formulation]\nkind = \"stabilized\"\nupdate_every = 3\n";
        ulsph_solver* a = ulsph_create(2, n, wx.data(), wv.data(), wvol.data(), opts.c_str(), 1);
        ulsph_mpi_solver* b = ulsph_mpi_create(world, 2, mine, mx.data(), mv.data(), mvol.data(), mfixed.data(),
                                               static_cast<long>(mfixed.size()), opts.c_str(), 1);
        int sa = a ? ulsph_fix(a, wfixed.data(), static_cast<long>(wfixed.size())) : 1;
        int sb = b ? 0 : 1;
        if (sa == 0) sa = ulsph_set_external_force(a, wf.data());
        if (sb == 0) sb = ulsph_mpi_set_external_force(b, mf.data());
        if (sa == 0) sa = ulsph_step(a, 31);
        if (sb == 0) sb = ulsph_mpi_step(b, 31);
        expect(sa == 0 && sb == 0, std::string("the stabilized UL steps on one process and on the ranks: ") +
                                       ulsph_mpi_last_error());
        for (const char* name : {"position", "velocity", "J"}) {
            const int nc = std::strcmp(name, "J") == 0 ? 1 : 2;
            std::vector<double> all(static_cast<std::size_t>(n * nc)), ours(static_cast<std::size_t>(mine * nc));
            const int ra = sa == 0 ? ulsph_read(a, name, all.data(), n * nc) : 1;
            const int rb = sb == 0 ? ulsph_mpi_read(b, name, ours.data(), mine * nc) : 1;
            const std::vector<double> slice(all.begin() + my_begin * nc, all.begin() + my_end * nc);
            expect(ra == 0 && rb == 0 && same_bits(slice, ours),
                   std::string("stabilized UL: ") + name + " of each rank's own particles is bitwise one process's");
        }
        ulsph_destroy(a);
        ulsph_mpi_destroy(b);
    }

    // An unstable run (a fixed time step far above the stable one): status 3 on every rank with
    // the one-process run's message, the particle in the concatenated numbering.
    {
        const std::string opts = "[discretization]\nspacing = 0.01\ndt = 0.004\n[material]\nshear_modulus = 0.3571e6\n"
                                 "bulk_modulus = 1.67e6\n";
        ulsph_solver* a = ulsph_create(2, n, wx.data(), wv.data(), wvol.data(), opts.c_str(), 1);
        ulsph_mpi_solver* b = ulsph_mpi_create(world, 2, mine, mx.data(), mv.data(), mvol.data(), mfixed.data(),
                                               static_cast<long>(mfixed.size()), opts.c_str(), 1);
        int sa = a ? ulsph_fix(a, wfixed.data(), static_cast<long>(wfixed.size())) : 1, sb = b ? 0 : 1;
        for (int k = 0; k < 400 && sa == 0; ++k) sa = ulsph_step(a, 1);
        for (int k = 0; k < 400 && sb == 0; ++k) sb = ulsph_mpi_step(b, 1);
        const std::string ea = ulsph_last_error(), eb = ulsph_mpi_last_error();
        const std::string prefix_a = "ulsph_step: ", prefix_b = "ulsph_mpi_step: ";
        expect(sa == 3 && sb == 3 && ea.rfind(prefix_a, 0) == 0 && eb.rfind(prefix_b, 0) == 0 &&
                   ea.substr(prefix_a.size()) == eb.substr(prefix_b.size()) && same_everywhere(eb),
               "an unstable run is status 3 on every rank with the one-process run's message: " + eb);
        ulsph_destroy(a);
        ulsph_mpi_destroy(b);
    }

    // Refused at creation, on every rank.
    const double x1[] = {0.0, 0.0, 0.01, 0.0}, vol1[] = {1e-4, 1e-4};
    const double xr[] = {0.02 * rank, 1.0, 0.02 * rank + 0.01, 1.0};
    ulsph_mpi_solver* s = ulsph_mpi_create(world, 2, 2, xr, nullptr, vol1, nullptr, 0,
                                           "[discretization]\nspacing = 0.01\n[material]\nshear_modulus = 1e6\n"
                                           "bulk_modulus = 3e6\n[formulation]\nkind = \"stabilized\"\n"
                                           "reference = \"filtered\"\n",
                                           1);
    expect(!s && ulsph_mpi_last_status() == 2 &&
               contains(ulsph_mpi_last_error(), "the filtered reference") &&
               same_everywhere(ulsph_mpi_last_error()),
           std::string("the filtered reference is refused with the message, on every rank: ") + ulsph_mpi_last_error());
    s = ulsph_mpi_create(world, 4, 2, x1, nullptr, vol1, nullptr, 0, options_tl, 1);
    expect(!s && ulsph_mpi_last_status() == 2 && contains(ulsph_mpi_last_error(), "rank 0 of") &&
               contains(ulsph_mpi_last_error(), "dim is 4 (expected 2 or 3)"),
           std::string("dim = 4 is refused naming dim: ") + ulsph_mpi_last_error());
    s = ulsph_mpi_create(world, 2, 2, rank == ranks - 1 ? nullptr : xr, nullptr, vol1, nullptr, 0, options_tl, 1);
    expect(!s && ulsph_mpi_last_status() == 2 &&
               contains(ulsph_mpi_last_error(), "ulsph_mpi_create: rank " + std::to_string(ranks - 1) + " of " +
                                                    std::to_string(ranks) + ": x is NULL") &&
               same_everywhere(ulsph_mpi_last_error()),
           std::string("a NULL x on the last rank alone is refused on every rank naming the rank and x: ") +
               ulsph_mpi_last_error());
    const long bad_fixed[] = {5};
    s = ulsph_mpi_create(world, 2, 2, xr, nullptr, vol1, bad_fixed, rank == 0 ? 1 : 0, options_tl, 1);
    expect(!s && ulsph_mpi_last_status() == 2 && contains(ulsph_mpi_last_error(), "rank 0 of") &&
               contains(ulsph_mpi_last_error(), "fixed constraint lists particle 5"),
           std::string("a fixed index outside the rank's particles is refused naming it: ") + ulsph_mpi_last_error());
    std::string other = std::string(options_tl) + (rank == 0 ? "" : "[formulation]\nkind = \"total\"\n");
    s = ulsph_mpi_create(world, 2, 2, xr, nullptr, vol1, nullptr, 0, other.c_str(), 1);
    expect(ranks == 1 || (!s && ulsph_mpi_last_status() == 2 && contains(ulsph_mpi_last_error(), "the ranks disagree") &&
                          contains(ulsph_mpi_last_error(), "options with fingerprint")),
           std::string("options that differ between ranks are refused: ") + ulsph_mpi_last_error());
    ulsph_mpi_destroy(s);
    s = ulsph_mpi_create(MPI_Comm_c2f(MPI_COMM_NULL), 2, 2, xr, nullptr, vol1, nullptr, 0, options_tl, 1);
    expect(!s && ulsph_mpi_last_status() == 2 && contains(ulsph_mpi_last_error(), "comm (") &&
               contains(ulsph_mpi_last_error(), "is not a communicator's handle"),
           std::string("MPI_COMM_NULL's handle is refused naming comm: ") + ulsph_mpi_last_error());
    expect(ulsph_mpi_step(nullptr, 1) == 2 && contains(ulsph_mpi_last_error(), "the solver is NULL") &&
               std::isnan(ulsph_mpi_time(nullptr)) && ulsph_mpi_count(nullptr) == -1,
           "a NULL handle is refused at once");

    if (rank == 0) std::printf("c_api_mpi: %d ranks, %d failures\n", ranks, failures);
    MPI_Finalize();
    return failures == 0 ? 0 : 1;
}
