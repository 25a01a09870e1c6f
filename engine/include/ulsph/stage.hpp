/// The stage interface. A stage is a loop plus plumbing; it declares the fields it reads and
/// writes (the pipeline, pipeline.hpp, allocates those and checks the order). The physics stages
/// are in stages.hpp; their loops are the kernels of kernels/.
#pragma once

#include "ulsph/state.hpp"

#include <string>
#include <vector>

namespace ulsph {

/// The rows of one of the state's gather-record buffers (State::stress_record, gradient_record,
/// force_record): per-particle records a stage packs for its neighbours' loops.
enum class Record { Stress, Gradient, Force };
inline constexpr int record_count = 3;

/// What a stage reads and writes. For a body distributed over processes (a process's part: its
/// own particles and ghosts, copies of other processes' particles that its own have as
/// neighbours) it also says what it reads of particles other than those it computes: those
/// values must be their owners' current ones on the ghosts, and the pipeline places the
/// exchanges that make them so (Pipeline::place_exchanges).
struct Access {
    std::vector<Field> reads;
    std::vector<Field> writes;
    /// Particle fields read at neighbours (or at ghosts, by a stage that computes ghosts too).
    std::vector<Field> gathers = {};
    /// Record rows read at neighbours, and record rows written for the own particles.
    std::vector<Record> gathers_records = {};
    std::vector<Record> writes_records = {};
    /// Pair fields read in neighbours' rows (the pair (j, i) of a neighbour j, State reverse pairs).
    std::vector<Field> gathers_pairs = {};
};

template <int D>
class Stage {
public:
    virtual ~Stage() = default;
    virtual std::string name() const = 0;
    virtual Access access() const = 0;
    virtual void run(StepContext<D>& ctx) = 0;
    /// Memory the stage keeps between runs (gather records, grids), for Solver::bytes().
    virtual std::size_t bytes() const { return 0; }

    /// A stage whose work on particle i reads and writes particle i's data only (no neighbours,
    /// no sums over particles) may say so and do that work by ranges. The pipeline then runs
    /// consecutive such stages of a phase as one loop of the pool, each chunk through all of
    /// them in order: one dispatch instead of one per stage, and a chunk's data stays on the core
    /// that has it. The results are those of run() one stage after the other, bit for bit.
    virtual bool by_ranges() const { return false; }
    virtual void run_range(StepContext<D>& /*ctx*/, Index /*begin*/, Index /*end*/) {}
    /// After the loop that ran run_range over every particle (serial bookkeeping).
    virtual void after_ranges(StepContext<D>& /*ctx*/) {}

    /// A stage that computes every particle of a process's part, ghosts included, from values its
    /// ghosts hold (the reference updates) says so: its writes then stay current on the ghosts.
    /// The others compute their own particles only, and what they write is stale on the ghosts
    /// until an exchange.
    virtual bool computes_ghosts() const { return false; }
    /// Right after an exchange placed for this stage has refreshed the ghosts' copies of `fields`
    /// (some of those it gathers): whatever the stage keeps of them (its gather records) is
    /// refreshed for the ghosts (State::ghosts).
    virtual void ghosts_refreshed(StepContext<D>& /*ctx*/, const std::vector<Field>& /*fields*/) {}
};

}  // namespace ulsph
