#include "ulsph/comm/runs.hpp"

#include "ulsph/comm/distributed.hpp"

#include <memory>

namespace ulsph::comm {
namespace {

/// The runner's group over a DistributedSolver built from the scene's generator: each rank builds
/// every R-th particle of the body (every particle enumerated and the others skipped) for the
/// first cut, then its part's box and the ghosts' surroundings (the scene by sub-box).
template <int D>
class MpiSolverGroup final : public SolverGroup<D> {
public:
    MpiSolverGroup(const BodySource<D>& source, const Settings& settings, Communicator comm, int threads) : comm_(comm) {
        const ShareSource<D> builder = [&source](const std::function<bool(Index, const Vec<D>&)>& keep, Body<D>& body,
                                                 std::vector<Index>& index) {
            SceneSetup<D> s = source(keep);
            body = std::move(s.body);
            index = std::move(s.index);
        };
        solver_ = std::make_unique<DistributedSolver<D>>(builder, settings, comm, threads);
        total_ = solver_->size();
    }
    Solver<D>& stepper() override { return solver_->local(); }
    void evaluate() override { solver_->evaluate(); }
    void step() override { solver_->step(); }
    int max_of(int v) override { return static_cast<int>(comm_.max(static_cast<double>(v))); }
    double sum_of(double v) override {
        double s = 0.0;  // in rank order: the same bits on every rank
        for (double x : gather_of(std::vector<double>{v})) s += x;
        return s;
    }
    void sum_of(std::span<ExactSum> sums) override { comm_.sum(sums); }
    std::vector<double> gather_of(const std::vector<double>& mine) override {
        const std::vector<char> bytes = comm_.allgather_bytes(mine.data(), mine.size() * sizeof(double));
        std::vector<double> out(bytes.size() / sizeof(double));
        std::memcpy(out.data(), bytes.data(), bytes.size());
        return out;
    }
    double mean_neighbours() override {
        const State<D>& st = solver_->local().state();
        std::vector<std::int64_t> pairs{0};
        if (!st.lattice.empty())  // the stencil's neighbours (no lists)
            pairs[0] = st.lattice.neighbour_pairs();
        else
            for (const IndexRange& r : st.owned) pairs[0] += st.neighbours.offsets[static_cast<std::size_t>(r.end)] -
                                                             st.neighbours.offsets[static_cast<std::size_t>(r.begin)];
        comm_.sum(std::span<std::int64_t>(pairs));
        return static_cast<double>(pairs[0]) / static_cast<double>(total_);
    }
    int rank() const override { return comm_.rank(); }
    int processes() const override { return comm_.size(); }
    std::vector<std::pair<std::string, double>> figures() const override {
        const auto& s = *solver_;
        return {{"imbalance", s.balance().imbalance()},
                {"worst_imbalance", s.worst_imbalance()},
                {"updates_kept_part", static_cast<double>(s.kept_parts())},
                {"updates_made_part", static_cast<double>(s.repartitions() - s.kept_parts())},
                {"rebalances", static_cast<double>(s.rebalances())},
                {"repartition_seconds", s.repartition_seconds()},
                {"setup_seconds", s.setup_seconds()},
                {"setup_cpu_seconds", s.setup_cpu_seconds()}};
    }

private:
    Communicator comm_;
    Index total_ = 0;
    std::unique_ptr<DistributedSolver<D>> solver_;
};

}  // namespace

void distributed_runs(RunOptions& options, Communicator comm) {
    options.group_2d = [comm](const BodySource<2>& b, const Settings& s, int threads) -> std::unique_ptr<SolverGroup<2>> {
        return std::make_unique<MpiSolverGroup<2>>(b, s, comm, threads);
    };
    options.group_3d = [comm](const BodySource<3>& b, const Settings& s, int threads) -> std::unique_ptr<SolverGroup<3>> {
        return std::make_unique<MpiSolverGroup<3>>(b, s, comm, threads);
    };
    options.write_outputs = comm.rank() == 0;
    if (comm.rank() != 0) options.progress = ProgressMode::Off;
    // The run's estimate per rank, and the memory guard's limit per rank alike on every rank.
    options.limits.processes = comm.size();
    options.limits.processes_per_host = comm.ranks_per_host();
    options.limits.available_memory = comm.min(available_memory_bytes());
}

std::string why_not_distributed(const Settings& settings) { return distributed_unavailable(settings); }

std::string why_not_distributed(const SceneConfig& config) { return distributed_unavailable(config.settings); }

}  // namespace ulsph::comm
