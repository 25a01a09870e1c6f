#include "ulsph/pipeline.hpp"

#include <algorithm>
#include <sstream>

namespace ulsph {

template <int D>
SimulationFailure make_failure(const State<D>& s, Index internal, const std::string& reason) {
    std::ostringstream msg;
    msg.precision(6);
    const Index id = s.original_id.empty() ? internal : s.original_id[static_cast<std::size_t>(internal)];
    msg << "step " << s.step << ", t = " << s.time << " s: particle " << id;
    if (s.particles.has(Field::Position)) {
        const Vec<D> x = s.particles.vec(Field::Position).get(internal);
        msg << " at (";
        for (int a = 0; a < D; ++a) msg << (a ? ", " : "") << x[a];
        msg << ")";
    }
    msg << ": " << reason;
    return SimulationFailure(msg.str(), id, s.step, s.time);
}

template <int D>
Stage<D>& Pipeline<D>::add(Phase phase, std::unique_ptr<Stage<D>> stage) {
    return insert_before(phase, {}, std::move(stage));  // no stage is unnamed: at the end
}

template <int D>
Stage<D>& Pipeline<D>::insert_before(Phase phase, const std::string& before, std::unique_ptr<Stage<D>> stage) {
    auto& list = stages_[static_cast<int>(phase)];
    auto at = std::find_if(list.begin(), list.end(), [&](const Entry& e) { return e.timing.name == before; });
    Entry e;
    e.timing.name = stage->name();
    e.stage = std::move(stage);
    return *list.insert(at, std::move(e))->stage;
}

template <int D>
void Pipeline<D>::provide(Field f) {
    if (std::find(provided_.begin(), provided_.end(), f) == provided_.end()) provided_.push_back(f);
}

template <int D>
std::size_t Pipeline<D>::bytes() const {
    std::size_t b = 0;
    for (const auto& phase : stages_)
        for (const auto& e : phase) b += e.stage->bytes();
    return b;
}

template <int D>
std::vector<Field> Pipeline<D>::writes(Phase phase) const {
    std::vector<Field> out;
    for (const auto& e : stages_[static_cast<int>(phase)])
        for (Field f : e.stage->access().writes)
            if (std::find(out.begin(), out.end(), f) == out.end()) out.push_back(f);
    return out;
}

template <int D>
void Pipeline<D>::assemble(State<D>& state) const {
    std::vector<bool> available(field_count, false);
    for (Field f : provided_) available[static_cast<std::size_t>(f)] = true;
    // The solver runs the Evaluate phase's first stage, the F stage, (with the old reference)
    // right before every Update, so the Update phase may read what that stage writes.
    std::vector<bool> evaluated(field_count, false);
    const auto& evaluate = stages_[static_cast<int>(Phase::Evaluate)];
    const std::size_t lone = update_inputs_.empty() ? std::min<std::size_t>(1, evaluate.size())
                                                    : count_through(Phase::Evaluate, update_inputs_);
    for (std::size_t k = 0; k < lone; ++k)
        for (Field f : evaluate[k].stage->access().writes) evaluated[static_cast<std::size_t>(f)] = true;
    for (int k = 0; k < phase_count; ++k)
        for (const auto& e : stages_[k]) {
            const Access acc = e.stage->access();
            for (Field f : acc.reads)
                if (!available[static_cast<std::size_t>(f)] &&
                    !(k == static_cast<int>(Phase::Update) && evaluated[static_cast<std::size_t>(f)]))
                    throw std::logic_error("pipeline: stage '" + e.stage->name() + "' reads field '" +
                                           field_info(f).name + "', which no earlier stage writes");
            for (Field f : acc.writes) {
                available[static_cast<std::size_t>(f)] = true;
                if (is_structure(f)) continue;
                const bool pair = field_info(f).location == Location::Pair;
                // Pair fields are sized by the stage that builds the neighbour lists.
                if (!pair && !state.particles.has(f)) state.particles.allocate(f, state.n);
            }
        }
}

namespace {

/// A failure one process of a distributed body met in a phase, kept until the phase ends.
struct PendingFailure {
    std::int64_t stage = -1;  ///< the stage's place in the phase (-1: none)
    std::int64_t particle = 0, step = 0;
    double time = 0.0;
    std::string message;
};

/// Every process learns of the failures met in a phase and throws the same one: the earliest
/// stage's, and of those the lowest process's, which owns the lowest particles (the failure one
/// process would have stopped at).
void agree_on_failure(Distribution& d, const PendingFailure& mine) {
    // One small reduction per phase when nothing failed (the common case); the messages only then.
    if (!(d.max(mine.stage >= 0 ? 1.0 : 0.0) > 0.0)) return;
    std::vector<char> bytes(4 * sizeof(std::int64_t) + sizeof(double) + mine.message.size());
    const std::int64_t head[4] = {mine.stage, mine.particle, mine.step, static_cast<std::int64_t>(mine.message.size())};
    std::memcpy(bytes.data(), head, sizeof(head));
    std::memcpy(bytes.data() + sizeof(head), &mine.time, sizeof(double));
    std::memcpy(bytes.data() + sizeof(head) + sizeof(double), mine.message.data(), mine.message.size());
    const std::vector<char> all = d.gather(bytes.data(), bytes.size());
    PendingFailure first;
    for (std::size_t at = 0; at < all.size();) {
        std::int64_t h[4];
        PendingFailure f;
        std::memcpy(h, all.data() + at, sizeof(h));
        std::memcpy(&f.time, all.data() + at + sizeof(h), sizeof(double));
        f.stage = h[0], f.particle = h[1], f.step = h[2];
        f.message.assign(all.data() + at + sizeof(h) + sizeof(double), static_cast<std::size_t>(h[3]));
        at += sizeof(h) + sizeof(double) + static_cast<std::size_t>(h[3]);
        if (f.stage >= 0 && (first.stage < 0 || f.stage < first.stage)) first = std::move(f);
    }
    if (first.stage >= 0) throw SimulationFailure(first.message, first.particle, first.step, first.time);
}

}  // namespace

template <int D>
void Pipeline<D>::run(Phase phase, StepContext<D>& ctx) {
    if (!ctx.distribution) return run_stages(phase, ctx);
    // Distributed: a process that failed keeps taking part in the phase's exchanges (the others
    // would wait for it forever) and every process stops at the phase's end with the same failure.
    PendingFailure failed;
    run_stages(phase, ctx, [&](std::size_t k, const SimulationFailure& e) {
        if (failed.stage < 0) failed = {static_cast<std::int64_t>(k), e.particle(), e.step(), e.time(), e.what()};
    });
    agree_on_failure(*ctx.distribution, failed);
}

template <int D>
std::size_t Pipeline<D>::count_through(Phase phase, const std::string& last) const {
    const auto& list = stages_[static_cast<int>(phase)];
    for (std::size_t k = 0; k < list.size(); ++k)
        if (list[k].timing.name == last) return k + 1;
    return list.size();
}

template <int D>
void Pipeline<D>::run_through(Phase phase, const std::string& last, StepContext<D>& ctx) {
    const std::size_t count = count_through(phase, last);
    if (!ctx.distribution) return run_stages(phase, ctx, {}, count);
    PendingFailure failed;
    run_stages(
        phase, ctx,
        [&](std::size_t k, const SimulationFailure& e) {
            if (failed.stage < 0) failed = {static_cast<std::int64_t>(k), e.particle(), e.step(), e.time(), e.what()};
        },
        count);
    agree_on_failure(*ctx.distribution, failed);
}

template <int D>
void Pipeline<D>::run_stages(Phase phase, StepContext<D>& ctx, const FailureSink& failed, std::size_t count) {
    auto& list = stages_[static_cast<int>(phase)];
    const std::size_t stop = std::min(count, list.size());
    for (std::size_t k = 0; k < stop;) {
        const auto t0 = std::chrono::steady_clock::now();
        std::size_t end = k + 1;
        while (list[k].stage->by_ranges() && end < stop && list[end].stage->by_ranges()) ++end;
        if (end == k + 1) {
            if (failed) {
                try {
                    list[k].stage->run(ctx);
                } catch (const SimulationFailure& e) {
                    failed(k, e);
                }
            } else {
                list[k].stage->run(ctx);
            }
            list[k].timing.seconds += std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
            ++list[k].timing.calls;
            k = end;
            continue;
        }
        // Stages k..end-1 work particle by particle: one loop, each chunk through all of them.
        ctx.for_owned([&](Index b, Index e) {
            for (std::size_t q = k; q < end; ++q) list[q].stage->run_range(ctx, b, e);
        });
        for (std::size_t q = k; q < end; ++q) {
            list[q].stage->after_ranges(ctx);
            ++list[q].timing.calls;  // their time is the group's
        }
        // The group's timing entry, found once and kept on its first stage (stages are only ever
        // inserted, so the same first stage with as many members is the same group).
        Entry& first = list[k];
        if (first.group < 0 || first.group_size != end - k) {
            std::string name;
            for (std::size_t q = k; q < end; ++q) name += (q > k ? "+" : "") + list[q].timing.name;
            auto g = std::find_if(groups_.begin(), groups_.end(), [&](const StageTiming& t) { return t.name == name; });
            if (g == groups_.end()) g = groups_.insert(groups_.end(), StageTiming{name, 0.0, 0});
            first.group = static_cast<int>(g - groups_.begin());
            first.group_size = end - k;
        }
        StageTiming& g = groups_[static_cast<std::size_t>(first.group)];
        g.seconds += std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
        ++g.calls;
        k = end;
    }
}

template <int D>
std::vector<StageTiming> Pipeline<D>::timings() const {
    std::vector<StageTiming> out;
    for (const auto& phase : stages_)
        for (const auto& e : phase) out.push_back(e.timing);
    out.insert(out.end(), groups_.begin(), groups_.end());
    return out;
}

template <int D>
void Pipeline<D>::absorb_timings(const Pipeline& old) {
    for (int k = 0; k < phase_count; ++k) {
        std::vector<bool> used(old.stages_[k].size(), false);
        for (auto& e : stages_[k])
            for (std::size_t q = 0; q < old.stages_[k].size(); ++q)
                if (!used[q] && old.stages_[k][q].timing.name == e.timing.name) {
                    e.timing.seconds += old.stages_[k][q].timing.seconds;
                    e.timing.calls += old.stages_[k][q].timing.calls;
                    used[q] = true;
                    break;
                }
    }
    for (const StageTiming& g : old.groups_) {
        auto it = std::find_if(groups_.begin(), groups_.end(), [&](const StageTiming& t) { return t.name == g.name; });
        if (it == groups_.end()) {
            groups_.push_back(g);
        } else {
            it->seconds += g.seconds;
            it->calls += g.calls;
        }
    }
}

template <int D>
std::vector<std::string> Pipeline<D>::stage_names(Phase phase) const {
    std::vector<std::string> out;
    for (const auto& e : stages_[static_cast<int>(phase)]) out.push_back(e.stage->name());
    return out;
}

template <int D>
std::vector<std::string> Pipeline<D>::stage_names() const {
    std::vector<std::string> out;
    for (const auto& phase : stages_)
        for (const auto& e : phase) out.push_back(e.timing.name);
    return out;
}

const char* phase_name(Phase phase) {
    switch (phase) {
    case Phase::Setup: return "setup";
    case Phase::Update: return "update";
    case Phase::Evaluate: return "evaluate";
    case Phase::Advance: return "advance";
    }
    return "?";
}

template <int D>
std::vector<StageDescription> Pipeline<D>::describe() const {
    std::vector<StageDescription> out;
    for (int k = 0; k < phase_count; ++k)
        for (const auto& e : stages_[k]) out.push_back({static_cast<Phase>(k), e.stage->name(), e.stage->access()});
    return out;
}

template <int D>
std::vector<Field> Pipeline<D>::fields() const {
    std::vector<Field> out = provided_;
    for (const auto& phase : stages_)
        for (const auto& e : phase) {
            const Access acc = e.stage->access();
            out.insert(out.end(), acc.reads.begin(), acc.reads.end());
            out.insert(out.end(), acc.writes.begin(), acc.writes.end());
        }
    std::sort(out.begin(), out.end());
    out.erase(std::unique(out.begin(), out.end()), out.end());
    return out;
}

template class Pipeline<2>;
template class Pipeline<3>;
template SimulationFailure make_failure<2>(const State<2>&, Index, const std::string&);
template SimulationFailure make_failure<3>(const State<3>&, Index, const std::string&);

}  // namespace ulsph
