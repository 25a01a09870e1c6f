// The halo exchanges of a distributed body's pipeline, placed from the stages' declared gathers
// (Pipeline::place_exchanges): where each item (a particle field, a record buffer's rows, a pair
// field through reverse pairs) is stale on the ghosts and a stage reads it there.
#include "ulsph/pipeline.hpp"

#include <algorithm>
#include <array>
#include <bitset>
#include <string>

namespace ulsph {
namespace {

/// Items of the halo: particle fields, record buffers and pair fields, as bits.
struct Items {
    std::bitset<field_count> fields, pairs;
    std::bitset<record_count> records;
    bool any() const { return fields.any() || pairs.any() || records.any(); }
    Items operator&(const Items& o) const { return {fields & o.fields, pairs & o.pairs, records & o.records}; }
    Items& operator|=(const Items& o) {
        fields |= o.fields, pairs |= o.pairs, records |= o.records;
        return *this;
    }
    Items& operator-=(const Items& o) {
        fields &= ~o.fields, pairs &= ~o.pairs, records &= ~o.records;
        return *this;
    }
    bool operator==(const Items& o) const { return fields == o.fields && pairs == o.pairs && records == o.records; }
};

Items gathered(const Access& a) {
    Items i;
    for (Field f : a.gathers) i.fields.set(static_cast<std::size_t>(f));
    for (Field f : a.gathers_pairs) i.pairs.set(static_cast<std::size_t>(f));
    for (Record r : a.gathers_records) i.records.set(static_cast<std::size_t>(r));
    return i;
}

Items written(const Access& a) {
    Items i;
    for (Field f : a.writes) {
        if (f == Field::Neighbours) continue;
        if (field_info(f).location == Location::Pair)
            i.pairs.set(static_cast<std::size_t>(f));
        else
            i.fields.set(static_cast<std::size_t>(f));
    }
    for (Record r : a.writes_records) i.records.set(static_cast<std::size_t>(r));
    return i;
}

const char* record_name(Record r) {
    switch (r) {
    case Record::Stress: return "stress_record";
    case Record::Gradient: return "gradient_record";
    case Record::Force: return "force_record";
    }
    return "?";
}

/// Refreshes the ghosts' copies of some items from their owners (Distribution::exchange), then
/// tells the stage it was placed for (ghosts_refreshed).
template <int D>
class HaloExchange final : public Stage<D> {
public:
    HaloExchange(Items items, Stage<D>* consumer) : items_(items), consumer_(consumer) {
        for (int f = 0; f < field_count; ++f) {
            if (items_.fields.test(static_cast<std::size_t>(f))) fields_.push_back(static_cast<Field>(f));
            if (items_.pairs.test(static_cast<std::size_t>(f))) pairs_.push_back(static_cast<Field>(f));
        }
    }
    std::string name() const override {
        std::string n = "halo:";
        auto add = [&](const std::string& s) { n += (n.size() > 5 ? "+" : "") + s; };
        for (Field f : fields_) add(field_info(f).name);
        for (int r = 0; r < record_count; ++r)
            if (items_.records.test(static_cast<std::size_t>(r))) add(record_name(static_cast<Record>(r)));
        for (Field f : pairs_) add(std::string(field_info(f).name) + "(pairs)");
        return n;
    }
    Access access() const override {
        Access a;
        a.reads = fields_;
        a.reads.insert(a.reads.end(), pairs_.begin(), pairs_.end());
        return a;
    }
    void run(StepContext<D>& ctx) override {
        State<D>& s = ctx.state;
        std::vector<Distribution::Column> columns;
        for (Field f : fields_)
            for (int a = 0; a < component_count<D>(field_info(f).shape); ++a)
                columns.push_back({s.particles.component(f, a), 1});
        for (int r = 0; r < record_count; ++r) {
            if (!items_.records.test(static_cast<std::size_t>(r))) continue;
            AlignedBuffer& b = record(s, static_cast<Record>(r));
            // A buffer not made yet (or of another layout) has nothing for the ghosts.
            if (s.n > 0 && b.size() >= static_cast<std::size_t>(s.n) && b.size() % static_cast<std::size_t>(s.n) == 0)
                columns.push_back({b.data(), b.size() / static_cast<std::size_t>(s.n)});
        }
        ctx.distribution->exchange(columns);
        if (!pairs_.empty()) {
            std::vector<Distribution::Column> pair_columns;
            for (Field f : pairs_)
                for (int a = 0; a < component_count<D>(field_info(f).shape); ++a)
                    pair_columns.push_back({s.pairs.component(f, a), 1});
            ctx.distribution->exchange_pairs(s.neighbours, pair_columns);
        }
        if (consumer_) consumer_->ghosts_refreshed(ctx, fields_);
    }

private:
    static AlignedBuffer& record(State<D>& s, Record r) {
        switch (r) {
        case Record::Stress: return s.stress_record;
        case Record::Gradient: return s.gradient_record;
        case Record::Force: break;
        }
        return s.force_record;
    }
    Items items_;
    Stage<D>* consumer_;
    std::vector<Field> fields_, pairs_;
};

}  // namespace

template <int D>
void Pipeline<D>::place_exchanges() {
    for (auto& list : stages_)
        list.erase(std::remove_if(list.begin(), list.end(), [](const Entry& e) { return e.exchange; }), list.end());
    constexpr int setup = static_cast<int>(Phase::Setup), update = static_cast<int>(Phase::Update),
                  evaluate = static_cast<int>(Phase::Evaluate), advance = static_cast<int>(Phase::Advance);
    Items all_gathered;
    for (const auto& list : stages_)
        for (const Entry& e : list) all_gathered |= gathered(e.stage->access());
    Items moved;  // positions: moved outside the pipeline too (the time-step bound, a host)
    moved.fields.set(static_cast<std::size_t>(Field::Position));
    const std::size_t inputs = update_inputs_.empty() ? 1 : count_through(Phase::Evaluate, update_inputs_);

    // What is stale on the ghosts through each phase, from what is stale at its start: an
    // exchange before every stage that gathers a stale item, and at the end of the rare phases
    // for what they leave stale. `place` inserts those exchanges.
    struct Flow {
        Items exit, after_inputs;
    };
    auto walk = [&](int phase, Items stale, bool place) {
        Flow out;
        auto& list = stages_[phase];
        std::vector<Entry> placed;
        for (std::size_t k = 0; k < list.size(); ++k) {
            const Access a = list[k].stage->access();
            const Items need = gathered(a) & stale;
            if (need.any()) {
                stale -= need;
                if (place) {
                    Entry x;
                    x.stage = std::make_unique<HaloExchange<D>>(need, list[k].stage.get());
                    x.timing.name = x.stage->name();
                    x.exchange = true;
                    placed.push_back(std::move(x));
                }
            }
            const Items w = written(a) & all_gathered;
            if (list[k].stage->computes_ghosts())
                stale -= w;
            else
                stale |= w;
            if (place) placed.push_back(std::move(list[k]));
            if (phase == evaluate && k + 1 == inputs) out.after_inputs = stale;
        }
        // An empty Update phase (TL, no updates) never runs: nothing to place after it.
        if ((phase == setup || (phase == update && !list.empty())) && stale.any()) {
            if (place) {
                Entry x;
                x.stage = std::make_unique<HaloExchange<D>>(stale, nullptr);
                x.timing.name = x.stage->name();
                x.exchange = true;
                placed.push_back(std::move(x));
            }
            stale = Items{};
        }
        if (place) list = std::move(placed);
        out.exit = stale;
        return out;
    };
    // The phases' entry states to a fixed point (a handful of passes: the sets only grow).
    // Evaluate follows every phase (and itself, in the time-step bound), Update the F stage.
    std::array<Items, phase_count> entry{};
    entry[evaluate] = moved;
    for (int pass = 0; pass < 16; ++pass) {
        const Flow ev = walk(evaluate, entry[evaluate], false);
        Items u = ev.after_inputs;
        u |= ev.exit;
        Items e = moved;
        e |= walk(setup, entry[setup], false).exit;
        if (!stages_[update].empty()) e |= walk(update, u, false).exit;
        e |= walk(advance, ev.exit, false).exit;
        e |= ev.exit;
        const bool stable = e == entry[evaluate] && u == entry[update] && ev.exit == entry[advance];
        entry[evaluate] = e, entry[update] = u, entry[advance] = ev.exit;
        if (stable) break;
    }
    walk(setup, entry[setup], true);
    walk(update, entry[update], true);
    walk(evaluate, entry[evaluate], true);
    walk(advance, entry[advance], true);
}

template <int D>
bool Pipeline<D>::gathers_pairs() const {
    for (const auto& list : stages_)
        for (const Entry& e : list)
            if (!e.stage->access().gathers_pairs.empty()) return true;
    return false;
}

template void Pipeline<2>::place_exchanges();
template void Pipeline<3>::place_exchanges();
template bool Pipeline<2>::gathers_pairs() const;
template bool Pipeline<3>::gathers_pairs() const;

}  // namespace ulsph
