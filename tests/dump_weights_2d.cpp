// Prints the engine's weights on the 12 x 12 unit grid of tools/sph_weights.py's self-test
// (h = 1.3 dx, eta = 1, h = dx (1, 1)), one line per (i, j) pair in the grid's own numbering:
//   g i j gx gy                       corrected gradient weight g_j(x_i) (engine's L and w_ij)
//   H i j Hxx Hxy Hyx Hyy             corrected Hessian weight Hhat_j(x_i) (scalar reference)
//   Hh i j hx hy                      Hhat_j(x_i) h from the engine's factored data (stages)
//   s i j sx sy                       stabilized weight s_j(x_i)
// Self weights are printed with j = i. With the argument "quadratic" (formulation.hessian =
// quadratic, METHOD.md 6.2) it prints instead, from the stages' data, for neighbours only:
//   G2 i j gx gy                      quadratic gradient weight G2_j(x_i)
//   H2h i j hx hy                     quadratic Hessian weight H2_j(x_i) h
// and s i j sx sy from the scalar reference of the quadratic stabilized weights.
#include "reference/reference.hpp"
#include "ulsph/solver.hpp"

#include <cstdio>
#include <string>

using namespace ulsph;

int main(int argc, char** argv) {
    const bool quadratic = argc > 1 && std::string(argv[1]) == "quadratic";
    const int n = 12;
    Body<2> body;
    // The reference numbers X[i*n + j] = (i, j).
    for (int i = 0; i < n; ++i)
        for (int j = 0; j < n; ++j) {
            body.position.emplace_back(i, j);
            body.volume.push_back(1.0);
        }
    Settings s;
    s.spacing = 1.0;
    s.h_over_dx = 1.3;
    s.formulation = Formulation::Stabilized;
    s.eta = 1.0;
    s.h_scale = 1.0;
    if (quadratic) s.hessian = HessianForm::Quadratic;
    Solver<2> solver(body, s, 1);
    const auto& st = solver.state();
    const auto X = st.particles.vec(Field::RefPosition);
    const double* V = st.particles.scalar(Field::RefVolume);
    const Vec<2> h = Vec<2>::Constant(1.0);
    if (quadratic) {
        const auto G2 = st.pairs.vec(Field::QuadGrad), H2h = st.pairs.vec(Field::QuadHessH);
        for (Index i = 0; i < st.n; ++i) {
            const Index oi = st.original_id[static_cast<std::size_t>(i)];
            for (Index p = st.neighbours.begin(i); p < st.neighbours.end(i); ++p) {
                const Index oj = st.original_id[static_cast<std::size_t>(st.neighbours.indices[static_cast<std::size_t>(p)])];
                std::printf("G2 %lld %lld %.17g %.17g\n", (long long)oi, (long long)oj, G2.get(p)[0], G2.get(p)[1]);
                std::printf("H2h %lld %lld %.17g %.17g\n", (long long)oi, (long long)oj, H2h.get(p)[0], H2h.get(p)[1]);
            }
            for (const auto& [j, sj] : reference::stabilized_weights<2>(st, s, i, Field::RefPosition, Field::RefVolume))
                std::printf("s %lld %lld %.17g %.17g\n", (long long)oi,
                            (long long)st.original_id[static_cast<std::size_t>(j)], sj[0], sj[1]);
        }
        return 0;
    }
    for (Index i = 0; i < st.n; ++i) {
        const Index oi = st.original_id[static_cast<std::size_t>(i)];
        const auto g = reference::stored_weights<2>(st, i);
        const auto H = reference::corrected_hessian<2>(st, s, i, Field::RefPosition, Field::RefVolume);
        const Mat<2> Ah = st.particles.mat(Field::HessianA).get(i);
        Vec<2> gself = Vec<2>::Zero();
        for (std::size_t k = 0; k < g.size(); ++k) {
            const Index p = st.neighbours.begin(i) + static_cast<Index>(k);
            const Index j = st.neighbours.indices[static_cast<std::size_t>(p)];
            const Index oj = st.original_id[static_cast<std::size_t>(j)];
            gself -= g[k];
            std::printf("g %lld %lld %.17g %.17g\n", (long long)oi, (long long)oj, g[k][0], g[k][1]);
            const Mat<2>& Hk = H.neighbours[k];
            std::printf("H %lld %lld %.17g %.17g %.17g %.17g\n", (long long)oi, (long long)oj, Hk(0, 0), Hk(0, 1), Hk(1, 0),
                        Hk(1, 1));
            const Vec<2> dX = X.get(i) - X.get(j);
            const double w = st.pairs.scalar(Field::PairWeight)[p], wa = st.pairs.scalar(Field::HessianPairWeight)[p];
            const Vec<2> Hh = wa * dX.dot(h) * dX + w * h + V[j] * (Ah * dX);
            std::printf("Hh %lld %lld %.17g %.17g\n", (long long)oi, (long long)oj, Hh[0], Hh[1]);
        }
        std::printf("g %lld %lld %.17g %.17g\n", (long long)oi, (long long)oi, gself[0], gself[1]);
        std::printf("H %lld %lld %.17g %.17g %.17g %.17g\n", (long long)oi, (long long)oi, H.self(0, 0), H.self(0, 1),
                    H.self(1, 0), H.self(1, 1));
        const Vec<2> sh = st.particles.vec(Field::HessianSelf).get(i);
        std::printf("Hh %lld %lld %.17g %.17g\n", (long long)oi, (long long)oi, sh[0], sh[1]);
        for (const auto& [j, sj] : reference::stabilized_weights<2>(st, s, i, Field::RefPosition, Field::RefVolume))
            std::printf("s %lld %lld %.17g %.17g\n", (long long)oi, (long long)st.original_id[static_cast<std::size_t>(j)],
                        sj[0], sj[1]);
    }
    return 0;
}
