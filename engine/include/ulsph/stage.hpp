/// The stage interface. A stage is a loop plus plumbing; it declares the fields it reads and
/// writes (the pipeline, pipeline.hpp, allocates those and checks the order). The physics stages
/// are in stages.hpp; their loops are the kernels of kernels/.
#pragma once

#include "ulsph/state.hpp"

#include <string>
#include <vector>

namespace ulsph {

struct Access {
    std::vector<Field> reads;
    std::vector<Field> writes;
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
};

}  // namespace ulsph
