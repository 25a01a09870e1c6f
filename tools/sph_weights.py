#!/usr/bin/env -S /usr/bin/python3
"""Dense 2-D corrected-SPH weights for an arbitrary point set (METHOD.md sections 2, 3, 6, 6.2).

Every function works on the separation array d[i, j] = x_j - x_i (N x N x 2), so the caller decides
the geometry: `separations(X, box)` gives it for a point set, with minimum-image distances when a
periodic box is given (the support 2h must then be below half of each box side). Array conventions
(those of the numpy script the method was specified with):

  G[i, j]     = g_j(x_i)       corrected gradient weight (section 3), self weight included
  Hh[i, j]    = Hhat_j(x_i)    paper corrected Hessian weight, 2 x 2 (section 6)
  G2[i, j]    = G2_j(x_i)      quadratic-exact MLS gradient weight (section 6.2)
  H2[i, j]    = H2_j(x_i)      quadratic-exact MLS Hessian weight, symmetric 2 x 2:
                               sum_j psi_j H2_j(x_i) = Hessian of psi for every quadratic psi
  S[i, j]     = s_j(x_i)       stabilized gradient weight
  Phi[i, j]   = phi_j(x_i)     linear-MLS filter (interpolation) weight, self included
  D[i, j]     = D_j(x_i)       bracket weight: D psi(x_i) = sum_j psi_j D_j(x_i)
                               = [Hessian estimate - grad(grad psi)] h

Kernels: 'cubic' (M4 spline, sigma = 10/(7 pi h^2)) and 'wendland' (C2, sigma = 7/(4 pi h^2),
W = sigma (1 - q/2)^4 (2q + 1)), both with support 2h, q = r/h.

Run as a script with --selftest to check the kernels, the patch and quadratic-exactness properties
and the filter on jittered and periodic lattices, and, when the optional numpy script the method was
specified with is checked out next to the repository, to compare with it on its 12 x 12 grid
(h = 1.3 dx, eta = 1, h-vector dx (1, 1))."""
import contextlib
import io
import os
import runpy
import sys

import numpy as np

# Optional: the numpy script the method was first specified with, when a checkout of it sits next
# to the repository. The self-test compares with it only then; everything else is self-contained.
REFERENCE = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "shared",
                         "reference", "stabilization_2d.py")


def kernel(name, r, h):
    """W, W'(r), W''(r) of the 2-D kernel `name` at distances r (any shape)."""
    q = r / h
    if name == "cubic":
        s = 10.0 / (7.0 * np.pi * h * h)
        w = np.where(q < 1, 1 - 1.5 * q**2 + 0.75 * q**3, np.where(q < 2, 0.25 * (2 - q)**3, 0.0))
        d1 = np.where(q < 1, -3 * q + 2.25 * q**2, np.where(q < 2, -0.75 * (2 - q)**2, 0.0)) / h
        d2 = np.where(q < 1, -3 + 4.5 * q, np.where(q < 2, 1.5 * (2 - q), 0.0)) / h**2
    elif name == "wendland":
        s = 7.0 / (4.0 * np.pi * h * h)
        t = np.where(q < 2, 1 - 0.5 * q, 0.0)
        w = t**4 * (2 * q + 1)
        d1 = -5.0 * q * t**3 / h
        d2 = 5.0 * t**2 * (2 * q - 1) / h**2
    else:
        raise ValueError(f"unknown kernel {name!r} (cubic, wendland)")
    return s * w, s * d1, s * d2


def separations(X, box=None):
    """d[i, j] = x_j - x_i, minimum image if box = (Lx, Ly) is given."""
    d = X[None, :, :] - X[:, None, :]
    if box is not None:
        box = np.asarray(box, float)
        d = d - box * np.round(d / box)
    return d


def _kernel_fields(d, h, kern):
    dist = np.sqrt((d * d).sum(-1))
    W, W1, W2 = kernel(kern, dist, h)
    nb = dist < 2 * h                                  # neighbour set (self included)
    pos = dist > 1e-12 * h
    safe = np.where(pos, dist, 1.0)
    e = np.where(pos[..., None], -d / safe[..., None], 0.0)   # unit vector of x_i - x_j
    return dist, W, W1, W2, nb, pos, safe, e


def _check_inv(M, what):
    c = np.linalg.cond(M)
    bad = np.where(~np.isfinite(c) | (c > 1e12))[0]
    if len(bad):
        raise np.linalg.LinAlgError(f"{what} moment matrix near-singular at particle {bad[0]} "
                                    f"(cond {c[bad[0]]:.3g}; {len(bad)} particles)")
    return np.linalg.inv(M)


def corrected_gradient(d, V, h, kern="cubic"):
    """G[i, j] = g_j(x_i) of section 3 (self weight -sum of the others)."""
    N = d.shape[0]
    dist, W, W1, W2, nb, pos, safe, e = _kernel_fields(d, h, kern)
    gradW = W1[..., None] * e                           # grad wrt x_i of W(|x_i - x_j|)
    M = np.einsum("j,ija,ijb->iab", V, gradW, d)
    L = _check_inv(M, "gradient correction")
    G = V[None, :, None] * np.einsum("iab,ijb->ija", L, gradW)
    idx = np.arange(N)
    G[idx, idx] = 0.0
    G[idx, idx] = -G.sum(axis=1)
    return G


def paper_hessian(d, V, h, kern="cubic"):
    """Hh[i, j] = Hhat_j(x_i) = V_j Htilde_j(x_i), section 6, as stabilization_2d.py does it."""
    N = d.shape[0]
    dist, W, W1, W2, nb, pos, safe, e = _kernel_fields(d, h, kern)
    I2 = np.eye(2)
    ee = e[..., :, None] * e[..., None, :]
    HW = np.where(pos[..., None, None],
                  W2[..., None, None] * ee + (W1 / safe)[..., None, None] * (I2 - ee),
                  W2[..., None, None] * I2)
    HW = np.where(nb[..., None, None], HW, 0.0)
    dn = np.where(nb[..., None], d, 0.0)               # r = x_k - x_i over the neighbour set
    Mx = np.einsum("k,ika,ikb->iab", V, dn, dn)
    T = np.einsum("k,ikab,ikc->iabc", V, HW, dn)
    A = np.einsum("iabc,icd->iabd", T, _check_inv(Mx, "Hessian correction"))
    B = (-np.einsum("k,ikab->iab", V, HW) + np.einsum("iabc,ic->iab", A, np.einsum("k,ikc->ic", V, dn))
         ) / V[:, None, None]
    Ht = HW - np.einsum("iabc,ijc->ijab", A, dn)       # A . (x_i - x_j), neighbours only
    idx = np.arange(N)
    Ht[idx, idx] += B
    return V[None, :, None, None] * Ht


def quadratic_mls(d, V, h, kern="cubic"):
    """G2[i, j], H2[i, j] of section 6.2: basis [d1, d2, d1^2/2, d1 d2, d2^2/2], omega_j = V_j W,
    a_j = omega_j M^-1 p(d_j), self weight -sum. H2 is the symmetric 2 x 2 [[a3, a4], [a4, a5]]."""
    N = d.shape[0]
    dist, W, W1, W2, nb, pos, safe, e = _kernel_fields(d, h, kern)
    d1, d2 = d[..., 0], d[..., 1]
    p = np.stack([d1, d2, 0.5 * d1 * d1, d1 * d2, 0.5 * d2 * d2], axis=-1)
    om = np.where(nb, V[None, :] * W, 0.0)
    M = np.einsum("ij,ija,ijb->iab", om, p, p)
    a = om[..., None] * np.einsum("iab,ijb->ija", _check_inv(M, "quadratic MLS"), p)
    idx = np.arange(N)
    a[idx, idx] = 0.0
    a[idx, idx] = -a.sum(axis=1)
    G2 = a[..., :2].copy()
    H2 = np.stack([np.stack([a[..., 2], a[..., 3]], -1), np.stack([a[..., 3], a[..., 4]], -1)], -2)
    return G2, H2


def linear_filter(d, V, h, kern="cubic"):
    """Phi[i, j] = phi_j(x_i): linear-MLS (linearly corrected Shepard) interpolation weights at the
    particles themselves, self included: phi_j = omega_j [1, 0, 0] M^-1 [1, d_j], omega_j = V_j W(|d_j|),
    M = sum_j omega_j p p^T, p = [1, d]. Then sum_j phi_j = 1 and sum_j phi_j d_j = 0 (affine fields
    reproduced exactly); on a regular lattice it is the plain Shepard sum omega_j / sum omega."""
    dist, W, W1, W2, nb, pos, safe, e = _kernel_fields(d, h, kern)
    om = np.where(nb, V[None, :] * W, 0.0)
    p = np.concatenate([np.ones(d.shape[:2] + (1,)), d], axis=-1)
    M = np.einsum("ij,ija,ijb->iab", om, p, p)
    c = _check_inv(M, "linear filter")[:, 0, :]          # first row of M^-1
    return om * np.einsum("ia,ija->ij", c, p)


def point_gradient(d, V, h, kern="cubic"):
    """Gp[s, j] = g_j(y_s): the corrected gradient at points y_s that are not particles (stress
    points), d[s, j] = x_j - y_s, V the particles' volumes. The normalized form of Randles &
    Libersky, grad psi(y) = L sum_j V_j (psi_j - psibar(y)) grad W_j(y), L = M^-1,
    M = sum_j V_j grad W_j(y) (x) d_j (section 3's moment matrix, at a point without a particle);
    there is no particle value at y, so psibar(y) = sum_j phi_j(y) psi_j is the linear-MLS
    interpolant (linear_filter evaluated at y). Then g_j = L [V_j grad W_j(y) - phi_j(y) beta],
    beta = sum_k V_k grad W_k(y): sum_j g_j = 0, and, because sum_j phi_j d_j = 0,
    sum_j x_j (x) g_j = I on any point set (linear fields have their exact gradient)."""
    dist, W, W1, W2, nb, pos, safe, e = _kernel_fields(d, h, kern)
    gradW = W1[..., None] * e                           # grad wrt y of W(|y - x_j|)
    L = _check_inv(np.einsum("j,sja,sjb->sab", V, gradW, d), "stress-point gradient")
    beta = np.einsum("j,sja->sa", V, gradW)
    phi = linear_filter(d, V, h, kern)
    return np.einsum("sab,sjb->sja", L, V[None, :, None] * gradW - phi[..., None] * beta[:, None, :])


def point_quadratic_mls(d, V, h, kern="cubic"):
    """G2[s, j], H2[s, j] at points y_s that are not particles, d[s, j] = x_j - y_s: the
    kernel-weighted least-squares fit of section 6.2 with the constant in the basis (there is no
    particle value at y to subtract), p = [1, d1, d2, d1^2/2, d1 d2, d2^2/2] evaluated at d/h,
    omega_j = V_j W(|d_j|), a_j = omega_j M^-1 p(d_j/h); the gradient weights a_1..2 / h and the
    Hessian weights a_3..5 / h^2 are exact on every quadratic field."""
    dist, W, W1, W2, nb, pos, safe, e = _kernel_fields(d, h, kern)
    q1, q2 = d[..., 0] / h, d[..., 1] / h
    p = np.stack([np.ones_like(q1), q1, q2, 0.5 * q1 * q1, q1 * q2, 0.5 * q2 * q2], axis=-1)
    om = np.where(nb, V[None, :] * W, 0.0)
    M = np.einsum("sj,sja,sjb->sab", om, p, p)
    a = om[..., None] * np.einsum("sab,sjb->sja", _check_inv(M, "stress-point quadratic MLS"), p)
    G2 = a[..., 1:3] / h
    H2 = np.stack([np.stack([a[..., 3], a[..., 4]], -1), np.stack([a[..., 4], a[..., 5]], -1)], -2) / (h * h)
    return G2, H2


def bracket(G, Hest, Ginner, hvec):
    """D[i, j] = Hest_j(x_i) h - sum_k Ginner_j(x_k) (g_k(x_i) . h)  (N x M x 2): i and k run over
    the points G is built on (N), j over the points the inner and Hessian weights gather from (M;
    M = N for particles, the particles around stress points for stress_point_weights)."""
    gh = G @ hvec                                        # gh[i, k] = g_k(x_i) . h
    N = G.shape[0]
    GG = (gh @ Ginner.reshape(N, -1)).reshape(Ginner.shape)  # sum_k gh[i,k] Ginner[k, j, a]
    return Hest @ hvec - GG


def stabilized(G, Hest, Ginner, eta, hvec):
    """s_j(x_i) = g_j(x_i) + eta D_j(x_i)."""
    return G + eta * bracket(G, Hest, Ginner, hvec)


def stress_point_weights(d_sp, Vp, d_ss, Vs, h, kern="cubic", eta=0.0, hvec=None):
    """S[s, j] = s_j(y_s): gradient weights at stress points y_s from the particles x_j,
    d_sp[s, j] = x_j - y_s, d_ss[s, k] = y_k - y_s, Vp and Vs the particles' and the stress points'
    volumes. eta = 0: point_gradient. Otherwise the quadratic-exact Hessian difference of
    section 6.2 moved to the stress points: s_j = g_j + eta D_j with
    D_j(y_s) = H2_j(y_s) h - sum_k G2_j(y_k) (gs_k(y_s) . h), H2, G2 from point_quadratic_mls and gs
    the corrected gradient among the stress points (section 3, self weight included); D is zero on
    every quadratic field, and sum_j s_j = 0, sum_j x_j (x) s_j = I still hold."""
    G = point_gradient(d_sp, Vp, h, kern)
    if eta == 0:
        return G
    G2, H2 = point_quadratic_mls(d_sp, Vp, h, kern)
    return G + eta * bracket(corrected_gradient(d_ss, Vs, h, kern), H2, G2, hvec)


def all_weights(d, V, h, kern="cubic", forms=("paper", "quad")):
    """Dict with G and, per form, the pair (Hest, Ginner): paper (Hh, G), quad (H2, G2)."""
    out = {"G": corrected_gradient(d, V, h, kern)}
    if "paper" in forms:
        out["paper"] = (paper_hessian(d, V, h, kern), out["G"])
    if "quad" in forms:
        G2, H2 = quadratic_mls(d, V, h, kern)
        out["quad"] = (H2, G2)
        out["G2"], out["H2"] = G2, H2
    return out


def lattice(n, m=None, dx=1.0):
    m = n if m is None else m
    ix, iy = np.meshgrid(np.arange(n), np.arange(m), indexing="ij")
    idx = np.stack([ix.ravel(), iy.ravel()], -1)
    return dx * idx.astype(float), idx


def selftest(verbose=True):
    ok = True

    def report(name, val, tol):
        nonlocal ok
        good = val < tol
        ok &= good
        if verbose:
            print(f"  {'ok ' if good else 'BAD'} {name}: {val:.2e} (< {tol:g})")

    print("kernels (normalisation by a fine lattice sum, W' and W'' by central differences):")
    for kern in ("cubic", "wendland"):
        hh, s = 1.0, 0.02
        ax = np.arange(-2.2, 2.2 + s / 2, s)
        r = np.hypot(*np.meshgrid(ax, ax))
        report(f"{kern}: |sum W dA - 1|", abs(kernel(kern, r, hh)[0].sum() * s * s - 1), 1e-6)
        rr = np.linspace(0.05, 1.95, 39)
        e = 1e-6
        w, w1, w2 = kernel(kern, rr, hh)
        report(f"{kern}: W' vs FD", np.abs((kernel(kern, rr + e, hh)[0] - kernel(kern, rr - e, hh)[0]) / (2 * e) - w1).max(), 1e-6)
        report(f"{kern}: W'' vs FD", np.abs((kernel(kern, rr + e, hh)[1] - kernel(kern, rr - e, hh)[1]) / (2 * e) - w2).max(), 1e-5)
    X, _ = lattice(12)
    hvec = np.ones(2)
    if os.path.exists(REFERENCE):
        argv = sys.argv
        sys.argv = [REFERENCE, "1.3"]
        with contextlib.redirect_stdout(io.StringIO()):
            ref = runpy.run_path(REFERENCE)
        sys.argv = argv
        X = ref["X"]
        V = np.full(len(X), 1.0)
        W = all_weights(separations(X), V, 1.3, "cubic")
        S = stabilized(W["G"], *W["paper"], 1.0, hvec)
        print("reference 12 x 12 grid, h = 1.3 dx, eta = 1 (relative to the largest weight):")
        report("G  vs reference", np.abs(W["G"] - ref["G"]).max() / np.abs(ref["G"]).max(), 1e-13)
        report("Hh vs reference", np.abs(W["paper"][0] - ref["Hh"]).max() / np.abs(ref["Hh"]).max(), 1e-13)
        report("S  vs reference", np.abs(S - ref["S"]).max() / np.abs(ref["S"]).max(), 1e-13)
    else:
        print("the optional numpy reference script is not next to the repository: comparison skipped")
    V = np.full(len(X), 1.0)
    rng = np.random.default_rng(3)
    Xj = X + rng.uniform(-0.1, 0.1, X.shape)
    for kern in ("cubic", "wendland"):
        for hx in (1.3, 1.6):
            Wj = all_weights(separations(Xj), V, hx, kern)
            print(f"jittered 12 x 12, {kern}, h = {hx} dx:")
            Xc = Xj - Xj.mean(0)
            quads = [(Xc[:, 0]**2, np.array([[2, 0], [0, 0.]])), (Xc[:, 0] * Xc[:, 1], np.array([[0, 1], [1, 0.]])),
                     (Xc[:, 1]**2, np.array([[0, 0], [0, 2.]]))]
            e2 = max(np.abs(np.einsum("ijab,j->iab", Wj["H2"], f) - H).max() for f, H in quads)
            report("H2 exact on quadratics", e2, 1e-9)
            e2g = max(np.abs(np.einsum("ija,j->ia", Wj["G2"], f) - np.einsum("ab,ib->ia", H, Xc)).max()
                      for f, H in quads)
            report("G2 exact on quadratics", e2g, 1e-9)
            for form in ("paper", "quad"):
                Sj = stabilized(Wj["G"], *Wj[form], 1.5, hvec)
                report(f"{form}: |sum_j s_j|", np.abs(Sj.sum(1)).max(), 1e-10)
                report(f"{form}: |sum_j x_j (x) s_j - I|",
                       np.abs(np.einsum("ija,jb->iba", Sj, Xj) - np.eye(2)).max(), 1e-10)
            Ph = linear_filter(separations(Xj), V, hx, kern)
            report("filter: |sum_j phi_j - 1|", np.abs(Ph.sum(1) - 1).max(), 1e-12)
            report("filter: affine fields reproduced", np.abs(Ph @ (Xj - Xj.mean(0)) - (Xj - Xj.mean(0))).max(), 1e-10)
            Dq = bracket(Wj["G"], *Wj["quad"], hvec)
            report("quad: D on quadratics", max(np.abs(np.einsum("ija,j->ia", Dq, f)).max() for f, _ in quads), 1e-9)
    # stress points at the (jittered) cell centres of a jittered 12 x 12 set, no periodicity
    rng = np.random.default_rng(7)
    Xs = Xj[(X[:, 0] < 11) & (X[:, 1] < 11)] + 0.5 + rng.uniform(-0.1, 0.1, (121, 2))
    dsp, dss = Xj[None, :, :] - Xs[:, None, :], separations(Xs)
    Vs = np.ones(len(Xs))
    Xc = Xj - Xs.mean(0)
    quads = [(Xc[:, 0]**2, np.array([[2, 0], [0, 0.]])), (Xc[:, 0] * Xc[:, 1], np.array([[0, 1], [1, 0.]])),
             (Xc[:, 1]**2, np.array([[0, 0], [0, 2.]]))]
    Ys = Xs - Xs.mean(0)
    for kern in ("cubic", "wendland"):
        for hx in (1.3, 1.6):
            print(f"stress points at jittered cell centres of the jittered 12 x 12 set, {kern}, h = {hx} dx:")
            G2, H2 = point_quadratic_mls(dsp, V, hx, kern)
            report("point H2 exact on quadratics", max(np.abs(np.einsum("sjab,j->sab", H2, f) - H).max()
                                                       for f, H in quads), 1e-9)
            report("point G2 exact on quadratics", max(np.abs(np.einsum("sja,j->sa", G2, f) - Ys @ H.T).max()
                                                       for f, H in quads), 1e-9)
            for eta in (0.0, 1.5):
                Ss = stress_point_weights(dsp, V, dss, Vs, hx, kern, eta, hvec)
                report(f"eta {eta}: |sum_j s_j(y_s)|", np.abs(Ss.sum(1)).max(), 1e-10)
                report(f"eta {eta}: |sum_j x_j (x) s_j(y_s) - I|", np.abs(np.einsum("sja,jb->sba", Ss, Xj) - np.eye(2)).max(),
                       1e-10)
            Dq = bracket(corrected_gradient(dss, Vs, hx, kern), H2, G2, hvec)
            report("stress-point D on quadratics", max(np.abs(np.einsum("sja,j->sa", Dq, f)).max() for f, _ in quads), 1e-9)
    # periodic: translation invariance and sum_i g_j(x_i) = 0
    Xp, _ = lattice(10)
    Wp = all_weights(separations(Xp, (10, 10)), np.ones(100), 1.6, "cubic")
    print("periodic 10 x 10, h = 1.6 dx:")
    report("sum_i g_j(x_i)", np.abs(Wp["G"].sum(0)).max(), 1e-12)
    Sp = stabilized(Wp["G"], *Wp["paper"], 1.5, hvec)
    report("sum_i s_j(x_i) (paper)", np.abs(Sp.sum(0)).max(), 1e-12)
    print("selftest", "PASSED" if ok else "FAILED")
    return ok


if __name__ == "__main__":
    if "--selftest" in sys.argv:
        sys.exit(0 if selftest() else 1)
    print(__doc__)
