// The formulations' recipes: which stages each runs, phase by phase (not installed).
#pragma once

#include "ulsph/body.hpp"
#include "ulsph/contact.hpp"
#include "ulsph/pipeline.hpp"
#include "ulsph/stages.hpp"

#include <vector>

namespace ulsph {

/// What a recipe hands the solver besides the stages it placed.
template <int D>
struct Recipe {
    std::vector<Constraint<D>*> constraints;  ///< the body's constraints, in the Advance phase's order
    Contact<D>* contact = nullptr;            ///< the contact stage of a body with rigid shapes
};

/// Places the stages of settings.formulation (METHOD.md sections 4-6) in `pipeline`, with the pair
/// loops `loops` (Stencil or Csr, resolve_pair_loops), then the Advance phase for the body (kick,
/// its constraints, drift, contact); internal_of_original maps the body's constraint indices to
/// the engine's order (empty: they are in it, a part of a distributed body). `distributed`: the
/// body is a process's part (its stages then also write what its exchanges carry).
template <int D>
Recipe<D> add_formulation_stages(Pipeline<D>& pipeline, const Settings& settings, PairLoops loops,
                                 const Material& material, const Body<D>& body,
                                 const std::vector<Index>& internal_of_original, bool distributed);

}  // namespace ulsph
