// Run under mpirun by ctest (tests/CMakeLists.txt, with a timeout): a scene's body advanced by
// comm::DistributedSolver on the launcher's ranks gives, bit for bit, what one Solver process
// gives: positions, velocities, J and the energies after the steps, and the time step.
//
// Usage: mpi_distributed SCENE STEPS THREADS [section.key=value ...]
//        mpi_distributed --fail SCENE THREADS [section.key=value ...]
//        mpi_distributed --parts SCENE STEPS THREADS [section.key=value ...]
//        mpi_distributed --rebalance SCENE STEPS THREADS [section.key=value ...]
//        mpi_distributed --remade SCENE STEPS THREADS [section.key=value ...]
// --fail: the run must go unstable; every rank must stop with the one-process run's message.
// --parts: each rank passes its own slice of the body (DistributedSolver::from_parts).
// --remade: some reference updates must have kept the part and some made it anew (particles moved
// more than half the ghost skin).
// --rebalance (before SCENE): every reference update adopts the fresh cut of particle counts
// (a huge particle cost, not the set-up's cut by load) when it differs, so particles
// change owner (and the test asks that some did).
// Exits 0 when every check holds on every rank; rank 0 prints one line per check and a summary.
#include "ulsph/comm/distributed.hpp"
#include "ulsph/scenes.hpp"

#include <cstdio>
#include <cstring>
#include <exception>
#include <string>
#include <vector>

using namespace ulsph;

namespace {

int failures = 0;
bool rebalance_always = false;
bool remade = false;

void expect(const comm::Communicator& w, bool ok, const std::string& what) {
    const bool all_ok = !w.any(!ok);
    if (w.rank() == 0) std::printf("%s: %s\n", all_ok ? "ok  " : "FAIL", what.c_str());
    if (!all_ok) ++failures;
}

bool same_bits(const std::vector<double>& a, const std::vector<double>& b) {
    return a.size() == b.size() && std::memcmp(a.data(), b.data(), a.size() * sizeof(double)) == 0;
}

template <int D>
std::vector<double> read_one(Solver<D>& s, Quantity q) {
    std::vector<double> out(static_cast<std::size_t>(s.size() * quantity_components(q, D)));
    s.read(q, out);
    return out;
}

template <int D>
void compare_steps(const comm::Communicator& world, const SceneConfig& config, std::int64_t steps, int threads) {
    const SceneSetup<D> setup = build_scene<D>(config);
    Solver<D> one(setup.body, config.settings, threads);
    one.advance(steps);
    comm::DistributedSolver<D> many(setup.body, config.settings, world, threads);
    // Every update adopts the fresh cut of particle counts alone (not the set-up's load cut): particles migrate.
    if (rebalance_always) many.set_rebalancing(-1.0, -1.0, 1e6);
    many.advance(steps);
    const std::vector<Index> counts = many.own_counts();
    std::string parts;
    for (std::size_t r = 0; r < counts.size(); ++r) {
        if (r) parts += '/';
        parts += std::to_string(counts[r]);
    }
    if (world.rank() == 0)
        std::printf("scene %s: %lld particles on %d ranks (%s owned, %lld ghosts on rank 0), %d threads, %lld steps\n",
                    config.name.c_str(), static_cast<long long>(many.size()), world.size(), parts.c_str(),
                    static_cast<long long>(many.halo().ghosts()), threads, static_cast<long long>(steps));
    expect(world, many.local().pair_loops() == one.pair_loops(), "the ranks run the one-process run's pair loops");
    if (config.settings.formulation != Formulation::Total && config.settings.update_every > 0) {
        if (world.rank() == 0)
            std::printf("%lld reference updates: %lld kept the part, %lld made it anew, %lld of them with a new cut "
                        "(worst imbalance %.3f)\n",
                        static_cast<long long>(one.reference_updates()), static_cast<long long>(many.kept_parts()),
                        static_cast<long long>(many.repartitions() - many.kept_parts()),
                        static_cast<long long>(many.rebalances()), many.worst_imbalance());
        expect(world, one.reference_updates() > 0 && many.repartitions() == one.reference_updates() &&
                          many.local().reference_updates() == one.reference_updates(),
               "the ranks made every reference update of the one-process run");
        if (remade)
            expect(world, many.repartitions() - many.kept_parts() > 0 && many.kept_parts() > 0,
                   "some updates kept the part and some made it anew around the moved particles");
        if (rebalance_always) expect(world, many.rebalances() > 0, "some re-partitions moved the cuts (particles migrated)");
    }
    for (Quantity q : {Quantity::Position, Quantity::Velocity, Quantity::J, Quantity::DeformationGradient,
                       Quantity::ModeIndicator})
        expect(world, same_bits(read_one(one, q), many.read_all(q)),
               std::string(quantity_name(q)) + " of every particle is bitwise the one-process run's");
    const Energies a = one.energies(), b = many.energies();
    expect(world, a.kinetic == b.kinetic && a.strain == b.strain, "the energies are bitwise the one-process run's");
    if (config.settings.hourglass > 0.0)
        expect(world, one.hourglass_energy() == many.local().hourglass_energy() && one.hourglass_energy() > 0.0,
               "the energy the hourglass force took out is bitwise the one-process run's (and positive)");
    expect(world, one.dt() == many.local().dt() && one.time() == many.local().time(),
           "the time step and the clock are the one-process run's");
    expect(world, many.local().state().own_count() < many.size() || world.size() == 1,
           "each rank holds a part of the body, not all of it");
}

/// A host's own split: rank r holds a contiguous slice of the scene's body, in reverse order (its
/// own order); DistributedSolver::from_parts must give each rank, in that order, what one process
/// gives on the whole body the slices make in rank order.
template <int D>
void compare_parts(const comm::Communicator& world, const SceneConfig& config, std::int64_t steps, int threads) {
    const SceneSetup<D> setup = build_scene<D>(config);
    const Body<D>& body = setup.body;
    const Index n = body.size(), R = world.size();
    std::vector<Index> order;  // the whole body the slices make: slice by slice, each reversed
    Index my_begin = 0, my_end = 0;
    for (Index r = 0; r < R; ++r) {
        const Index b = r * n / R, e = (r + 1) * n / R;
        if (r == world.rank()) my_begin = static_cast<Index>(order.size()), my_end = my_begin + (e - b);
        for (Index i = e - 1; i >= b; --i) order.push_back(i);
    }
    std::vector<Index> place(static_cast<std::size_t>(n));
    for (Index k = 0; k < n; ++k) place[static_cast<std::size_t>(order[static_cast<std::size_t>(k)])] = k;
    auto subset = [&](Index from, Index to) {  // the particles order[from, to), renumbered from 0
        Body<D> part;
        for (Index k = from; k < to; ++k) {
            const auto o = static_cast<std::size_t>(order[static_cast<std::size_t>(k)]);
            part.position.push_back(body.position[o]);
            if (!body.velocity.empty()) part.velocity.push_back(body.velocity[o]);
            part.volume.push_back(body.volume[o]);
            if (!body.mass.empty()) part.mass.push_back(body.mass[o]);
        }
        auto local = [&](const std::vector<Index>& list) {
            std::vector<Index> out;
            for (Index i : list)
                if (const Index k = place[static_cast<std::size_t>(i)]; k >= from && k < to) out.push_back(k - from);
            return out;
        };
        part.fixed = local(body.fixed);
        for (const auto& s : body.symmetry) part.symmetry.push_back({local(s.particles), s.normal});
        part.shapes = body.shapes;
        return part;
    };
    Solver<D> one(subset(0, n), config.settings, threads);
    one.advance(steps);
    auto many = comm::DistributedSolver<D>::from_parts(subset(my_begin, my_end), config.settings, world, threads);
    many->advance(steps);
    if (world.rank() == 0)
        std::printf("scene %s: %lld particles, each rank's own slice in its own (reversed) order, %lld steps\n",
                    config.name.c_str(), static_cast<long long>(n), static_cast<long long>(steps));
    for (Quantity q : {Quantity::Position, Quantity::Velocity}) {
        const std::vector<double> all = read_one(one, q);
        const auto nc = static_cast<std::size_t>(quantity_components(q, D));
        const std::vector<double> mine(all.begin() + static_cast<std::ptrdiff_t>(static_cast<std::size_t>(my_begin) * nc),
                                       all.begin() + static_cast<std::ptrdiff_t>(static_cast<std::size_t>(my_end) * nc));
        expect(world, same_bits(mine, many->read_mine(q)),
               std::string(quantity_name(q)) + " of each rank's own particles, in its order, is bitwise one process's");
    }
}

template <int D>
void compare_failure(const comm::Communicator& world, const SceneConfig& config, int threads) {
    const SceneSetup<D> setup = build_scene<D>(config);
    std::string alone, together;
    try {
        Solver<D> one(setup.body, config.settings, threads);
        one.advance_to(config.end_time);
    } catch (const SimulationFailure& e) {
        alone = e.what();
    }
    try {
        comm::DistributedSolver<D> many(setup.body, config.settings, world, threads);
        many.advance_to(config.end_time);
    } catch (const SimulationFailure& e) {
        together = e.what();
    }
    if (world.rank() == 0) std::printf("one process: %s\n", alone.c_str());
    expect(world, !alone.empty(), "the one-process run fails");
    expect(world, together == alone, "every rank stops with the one-process run's failure message");
}

}  // namespace

int main(int argc, char** argv) {
    try {
        comm::Session session(&argc, &argv);
        const comm::Communicator world;
        std::vector<std::string> args(argv + 1, argv + argc);
        const bool fail = !args.empty() && args[0] == "--fail";
        const bool parts = !args.empty() && args[0] == "--parts";
        if (fail || parts) args.erase(args.begin());
        if (!args.empty() && args[0] == "--rebalance") rebalance_always = true, args.erase(args.begin());
        if (!args.empty() && args[0] == "--remade") remade = true, args.erase(args.begin());
        const std::size_t fixed_args = fail ? 2 : 3;
        if (args.size() < fixed_args) {
            std::fprintf(stderr, "usage: mpi_distributed SCENE STEPS THREADS [key=value ...] | --fail SCENE THREADS [key=value ...]\n");
            return 2;
        }
        std::vector<Override> overrides;
        for (std::size_t k = fixed_args; k < args.size(); ++k) overrides.push_back(parse_override(args[k]));
        const SceneConfig config = load_scene(args[0], overrides);
        const int threads = std::stoi(args[fixed_args - 1]);
        const std::int64_t steps = fail ? 0 : std::stoll(args[1]);
        if (config.dimension == 2)
            fail ? compare_failure<2>(world, config, threads)
            : parts ? compare_parts<2>(world, config, steps, threads) : compare_steps<2>(world, config, steps, threads);
        else
            fail ? compare_failure<3>(world, config, threads)
            : parts ? compare_parts<3>(world, config, steps, threads) : compare_steps<3>(world, config, steps, threads);
        if (world.rank() == 0) std::printf("mpi_distributed: %d ranks, %d failures\n", world.size(), failures);
        return failures == 0 ? 0 : 1;
    } catch (const std::exception& e) {
        std::fprintf(stderr, "mpi_distributed: %s\n", e.what());
        return 1;
    }
}
