/// The pipeline that holds the stages (stage.hpp), phase by phase: it allocates exactly the
/// fields the stages declare and checks that every read has an earlier writer.
#pragma once

#include "ulsph/stage.hpp"
#include "ulsph/state.hpp"

#include <chrono>
#include <functional>
#include <memory>
#include <string>
#include <vector>

namespace ulsph {

/// When the stages of a phase run within the solver loop.
enum class Phase {
    Setup,     ///< once, before the first step
    Update,    ///< at reference updates (updated Lagrangian), before Evaluate
    Evaluate,  ///< every step: from positions to forces
    Advance,   ///< every step: time integration and constraints
};
inline constexpr int phase_count = 4;

/// The phase's name as `ulsph describe` and ARCHITECTURE.md give it: "setup", "update", "evaluate", "advance".
const char* phase_name(Phase phase);

/// A stage as the pipeline holds it: its phase, name and declared reads and writes.
struct StageDescription {
    Phase phase;
    std::string name;
    Access access;
};

struct StageTiming {
    std::string name;
    double seconds = 0.0;
    std::int64_t calls = 0;
};

template <int D>
class Pipeline {
public:
    /// Fields the body provides before any stage runs.
    explicit Pipeline(std::vector<Field> provided) : provided_(std::move(provided)) {}

    Stage<D>& add(Phase phase, std::unique_ptr<Stage<D>> stage);
    /// Inserts the stage before the first one of the phase named `before` (at the end if none is).
    Stage<D>& insert_before(Phase phase, const std::string& before, std::unique_ptr<Stage<D>> stage);
    /// A field the host fills itself (such as external_force): it counts as available from the start.
    void provide(Field f);

    template <class S, class... Args>
    S& emplace(Phase phase, Args&&... args) {
        return static_cast<S&>(add(phase, std::make_unique<S>(std::forward<Args>(args)...)));
    }

    /// Checks the declared accesses (phase order Setup, Update, Evaluate, Advance; the Update phase
    /// may also read what Evaluate writes, since the solver evaluates with the old reference right
    /// before every update) and allocates every field a stage writes. Throws std::logic_error
    /// naming the stage and the field when a stage reads a field that neither the body nor an
    /// earlier stage provides.
    void assemble(State<D>& state) const;

    /// Runs the phase's stages in order. With a distribution (several processes), a stage's
    /// SimulationFailure is held until the phase has run on every process, then every process
    /// throws the same one (the earliest stage's, the lowest process's).
    void run(Phase phase, StepContext<D>& ctx);
    /// Runs the phase's stages in order up to and including the first one named `last` (as run()
    /// does, failures included); all of them if none is.
    void run_through(Phase phase, const std::string& last, StepContext<D>& ctx);
    /// The Evaluate stages the solver runs alone, through the one named `last` (the F stage), right
    /// before every reference update: the Update phase may read what they write (assemble()).
    void set_update_inputs(std::string last) { update_inputs_ = std::move(last); }
    const std::string& update_inputs() const { return update_inputs_; }
    bool empty(Phase phase) const { return stages_[static_cast<int>(phase)].empty(); }

    /// Memory the stages keep between runs (Stage::bytes).
    std::size_t bytes() const;
    /// The fields the stages of a phase write, in stage order, each once.
    std::vector<Field> writes(Phase phase) const;

    /// Seconds and calls per stage, in phase and stage order; then one entry per group of
    /// consecutive by-ranges stages run as one loop (named "kick+fixed_constraint+drift"), which
    /// holds the group's seconds (its stages count their calls with no seconds of their own).
    std::vector<StageTiming> timings() const;
    /// Adds another pipeline's seconds and calls to this one's stages of the same phase and name
    /// (and groups of the same name): a re-partitioned solver's (Solver::repart) timings go on.
    void absorb_timings(const Pipeline& old);
    std::vector<std::string> stage_names(Phase phase) const;
    /// Every stage's name, phase by phase (Setup, Update, Evaluate, Advance), as summary.json lists them.
    std::vector<std::string> stage_names() const;
    /// Every stage, phase by phase in order, with its declared access (what `ulsph describe` prints).
    std::vector<StageDescription> describe() const;
    /// The fields the pipeline has before any stage runs (the body's, and the host's: provide()).
    const std::vector<Field>& provided() const { return provided_; }
    /// Every field some stage reads or writes, and the body's.
    std::vector<Field> fields() const;

private:
    using FailureSink = std::function<void(std::size_t, const SimulationFailure&)>;
    void run_stages(Phase phase, StepContext<D>& ctx, const FailureSink& failed = {},
                    std::size_t count = static_cast<std::size_t>(-1));
    std::size_t count_through(Phase phase, const std::string& last) const;
    std::string update_inputs_;
    struct Entry {
        std::unique_ptr<Stage<D>> stage;
        StageTiming timing;
        int group = -1;              ///< the first stage of a group: its entry in groups_
        std::size_t group_size = 0;  ///< and how many stages it had then
    };
    std::vector<Field> provided_;
    std::vector<Entry> stages_[phase_count];
    std::vector<StageTiming> groups_;
};

}  // namespace ulsph
