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
};

}  // namespace ulsph
