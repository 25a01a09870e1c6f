// The cluster-pair kernels of kernels/ (cluster.hpp) against the scalar references of
// total_lagrangian_reference.hpp, on the jittered lattices of pair_problem.hpp (particle counts
// not multiples of 8), 2-D and 3-D, each weight source: the lists hold the CSR pairs, the
// results match the references and do not depend on how the clusters are split into ranges.
#include "experiments/cluster.hpp"
#include "ulsph/kernels/total_lagrangian_reference.hpp"
#include "pair_problem.hpp"

#include <doctest/doctest.h>

#include <algorithm>
#include <bit>
#include <cmath>
#include <vector>

using namespace ulsph::kernels;
using namespace ulsph::kernels::test;

namespace {

/// A problem whose weights are w_ij = V_j W'(r)/r (support 2.1: the lists' radius), so that the
/// OnTheFly source computes the same weights as the others stream.
template <int D>
struct ClusterProblem {
    Problem<D> pb;
    Clusters cl;
    std::vector<double> dense, packed;
    Kernel<D> kernel{KernelKind::CubicSpline, 1.05};
    ClusterProblem(int side, unsigned seed) : pb(side, seed) {
        for (std::int64_t i = 0; i < pb.n; ++i)
            for (std::int64_t p = pb.offsets[i]; p < pb.offsets[i + 1]; ++p) {
                const std::int64_t j = pb.indices[p];
                double r2 = 0.0;
                for (int a = 0; a < D; ++a) r2 += (pb.X[a][i] - pb.X[a][j]) * (pb.X[a][i] - pb.X[a][j]);
                pb.w[p] = pb.V[j] * kernel.d1_over_r(std::sqrt(r2));
            }
        cl = build_clusters(pb.pairs(), pb.n);
        dense.resize(cluster_size * cl.rows());
        packed.resize(std::size_t(packed_size(std::int64_t(pb.w.size()))));
        cluster_weights(pb.pairs(), pb.w.data(), cl, WeightSource::Dense, dense.data());
        cluster_weights(pb.pairs(), pb.w.data(), cl, WeightSource::Packed, packed.data());
    }
    ClusterWeights<D> weights(WeightSource s) const {
        return {s, s == WeightSource::Dense ? dense.data() : packed.data(), &kernel, pb.V.data()};
    }
};

constexpr WeightSource sources[] = {WeightSource::Dense, WeightSource::Packed, WeightSource::OnTheFly};

/// Runs call(range, out) once over all clusters and once over uneven ranges; checks the bits agree.
template <class Call>
void check_split(std::int64_t n, std::int64_t clusters, int comps, std::vector<std::vector<double>>& whole,
                 std::vector<std::vector<double>>& split, Call&& call) {
    whole.assign(comps, std::vector<double>(static_cast<std::size_t>(n), 0.0));
    split = whole;
    call(ClusterRange{0, clusters}, whole);
    for (std::int64_t b = 0; b < clusters; b += 3) call(ClusterRange{b, std::min(clusters, b + 3)}, split);
    for (int a = 0; a < comps; ++a) REQUIRE(whole[a] == split[a]);
}

template <int D>
void check_lists(int side) {
    const ClusterProblem<D> t(side, 31);
    const auto& cl = t.cl;
    CHECK(cl.n % cluster_size != 0);
    std::int64_t bits = 0;
    for (std::int64_t c = 0; c < cl.clusters; ++c)
        for (std::int64_t q = cl.offsets[c]; q < cl.offsets[c + 1]; ++q) {
            REQUIRE(cl.lanes[q] != 0);
            if (q > cl.offsets[c]) REQUIRE(cl.j[q] > cl.j[q - 1]);
            for (int ii = 0; ii < cluster_size; ++ii) {
                const std::int64_t i = cluster_size * c + ii;
                const bool pair = i < cl.n && std::binary_search(t.pb.indices.begin() + t.pb.offsets[i],
                                                                 t.pb.indices.begin() + t.pb.offsets[i + 1], cl.j[q]);
                REQUIRE(((cl.lanes[q] >> ii) & 1u) == unsigned(pair));
                bits += pair;
            }
        }
    CHECK(bits == t.pb.offsets.back());
    const ClusterFill fill = cluster_fill(t.pb.pairs(), t.pb.n);
    CHECK((fill.j8 > 0.0 && fill.j8 <= fill.j4 && fill.j4 <= fill.j1 && fill.j1 <= 1.0));
}

template <int D>
void check_deformation_gradient(int side, bool updated) {
    const ClusterProblem<D> t(side, 32);
    const Problem<D>& pb = t.pb;
    const MatIn<D> Fr = updated ? pb.template in<D * D>(pb.Fr) : MatIn<D>{};
    Aligned rec(gradient_record::stride * pb.n);
    gradient_record::pack_reference<D>(pb.template in<D>(pb.X), {0, pb.n}, rec.p);
    gradient_record::pack_positions<D>(pb.template in<D>(pb.x), {0, pb.n}, rec.p);
    std::vector<std::vector<double>> F(D * D), F2(D * D), first;
    for (WeightSource s : sources) {
        check_split(pb.n, t.cl.clusters, D * D, F, F2, [&](ClusterRange r, std::vector<std::vector<double>>& out) {
            MatOut<D> o{};
            for (int a = 0; a < D * D; ++a) o[a] = out[a].data();
            cluster_deformation_gradient<D>(t.cl.lists(), t.weights(s), pb.n, rec.p, pb.template in<D * D>(pb.L), Fr,
                                            r, o);
        });
        // Dense and Packed add the same weights in the same order.
        if (s == WeightSource::Dense) first = F;
        if (s == WeightSource::Packed) CHECK(F == first);
        double worst = 0.0;
        for (std::int64_t i = 0; i < pb.n; ++i) {
            const auto R = reference::deformation_gradient<D>(pb.pairs(), pb.w.data(), pb.template in<D>(pb.x),
                                                              pb.template in<D>(pb.X), pb.template in<D * D>(pb.L), Fr, i);
            for (int a = 0; a < D * D; ++a) worst = std::max(worst, std::abs(F[a][i] - R(a / D, a % D)) / R.norm());
        }
        CHECK(worst < 1e-13);
    }
}

template <int D>
void check_internal_force(int side) {
    const ClusterProblem<D> t(side, 33);
    const Problem<D>& pb = t.pb;
    Aligned rec(force_record::stride * pb.n);
    force_record::pack_reference<D>(pb.template in<D>(pb.X), {0, pb.n}, rec.p);
    force_record::pack_stress<D>(pb.template in<D * D>(pb.Lambda), {0, pb.n}, rec.p);
    std::vector<std::vector<double>> f(D), f2(D), first;
    for (WeightSource s : sources) {
        check_split(pb.n, t.cl.clusters, D, f, f2, [&](ClusterRange r, std::vector<std::vector<double>>& out) {
            VecOut<D> o{};
            for (int a = 0; a < D; ++a) o[a] = out[a].data();
            cluster_internal_force<D>(t.cl.lists(), t.weights(s), pb.n, rec.p, pb.template in<D>(pb.beta), pb.V.data(),
                                      r, o);
        });
        if (s == WeightSource::Dense) first = f;
        if (s == WeightSource::Packed) CHECK(f == first);
        double worst = 0.0;
        for (std::int64_t i = 0; i < pb.n; ++i) {
            const auto R = reference::internal_force<D>(pb.pairs(), pb.w.data(), pb.template in<D>(pb.X),
                                                        pb.template in<D * D>(pb.Lambda), pb.template in<D>(pb.beta),
                                                        pb.V.data(), i);
            for (int a = 0; a < D; ++a) worst = std::max(worst, std::abs(f[a][i] - R[a]) / R.norm());
        }
        CHECK(worst < 1e-13);
    }
}

}  // namespace

TEST_CASE("cluster lists hold every CSR pair once, j ascending") {
    check_lists<2>(15);
    check_lists<3>(7);
}

TEST_CASE("cluster deformation gradient matches the scalar reference, every weight source, 2-D and 3-D") {
    check_deformation_gradient<2>(15, false);
    check_deformation_gradient<2>(15, true);
    check_deformation_gradient<3>(7, false);
    check_deformation_gradient<3>(7, true);
}

TEST_CASE("cluster internal force matches the scalar reference, every weight source, 2-D and 3-D") {
    check_internal_force<2>(15);
    check_internal_force<3>(7);
}
