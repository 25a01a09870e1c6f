#!/usr/bin/python3
"""Symbol of the plain and stabilized corrected gradients for Fourier modes along x on the regular
12 x 12 unit grid (h = 1.3 dx, h-vector dx (1, 1)), with the weights of tools/sph_weights.py.

Usage: tools/stabilization_symbol.py [eta ...]      (default: 0.3 1.5)
Prints d/dx of exp(i k x) at an interior particle; the exact value is i k. The stabilization adds a
real part, which stiffens the high wavenumbers (|s|^2 > |g|^2) without creating new zeros along x."""
import os
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import sph_weights as sw  # noqa: E402

etas = [float(e) for e in sys.argv[1:]] or [0.3, 1.5]
X, _ = sw.lattice(12)
W = sw.all_weights(sw.separations(X), np.ones(len(X)), 1.3, "cubic", forms=("paper",))
G, Hh = W["G"], W["paper"][0]
GG = np.einsum("kja,ikb->ijab", G, G)
i0 = int(np.where((X[:, 0] == 5) & (X[:, 1] == 5))[0][0])
for eta in etas:
    S = G + eta * np.einsum("ijab,b->ija", Hh - GG, np.ones(2))
    print(f"eta = {eta}:   k dx   plain d/dx          stabilized d/dx     |s|^2 / |g|^2")
    for k in np.linspace(0, np.pi, 9)[1:]:
        psi = np.exp(1j * k * X[:, 0])
        g = (G[i0, :, 0] * psi).sum() / psi[i0]
        s = (S[i0, :, 0] * psi).sum() / psi[i0]
        ratio = abs(s) ** 2 / abs(g) ** 2 if abs(g) > 1e-12 else float("inf")
        print(f"          {k:5.3f}   {g.real:+.3f}{g.imag:+.3f}i      {s.real:+.3f}{s.imag:+.3f}i      {ratio:8.2f}")
