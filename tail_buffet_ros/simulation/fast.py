"""Fast exact simulation of the sampled closed loop, with voltage saturation.

The loop s_{k+1} = Phi s_k + L xi_k is linear between saturation events, so it is advanced in
windows of W samples with matrix-matrix products instead of W matrix-vector steps: each window is
split into S segments of B samples; the segments' zero-state responses run side by side (B batched
steps), the segment boundaries follow from Phi^B (S steps), and the boundaries' free responses
come out of the output maps C Phi^i in one product. That is B + S products on (n x n)(n x S)
blocks instead of W (n x n)(n x 1) ones, and the same numbers up to rounding.

Saturation: where an applied voltage V_j = C_V s_j leaves [-limit, limit], the clipped difference
d_j enters the plant as G d_j (G: the voltage input of the loop state), and by superposition
every later output of the window moves by C Phi^i G d_j. Events are processed in time order, so
each clip sees the corrections of the earlier ones; the result is exactly the sample-by-sample
saturated recursion of :func:`tail_buffet_ros.simulation.integrate.simulate`. Superposition is
only used while the linear loop's impulse responses stay bounded over a window (growth below
:data:`MAX_GROWTH`); a loop that is unstable without saturation, held in check only by the
clipping, is advanced sample by sample instead.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .integrate import DiscreteLoop


#: Largest growth of ||Phi^i G|| over a window for which superposed corrections stay accurate.
MAX_GROWTH = 1e6


@dataclass(frozen=True)
class FastResult:
    """z_A (n_steps,), applied voltages V (n_steps, m), number of samples with a clipped voltage."""

    z_A: np.ndarray
    V: np.ndarray
    saturated_samples: int


class WindowedLoop:
    """Pre-computed powers of one sampled loop for windows of ``block * block`` samples."""

    def __init__(self, loop: DiscreteLoop, block: int = 32) -> None:
        self.loop, self.B = loop, block
        self.W = block * block
        self.C = np.vstack([loop.C_A, loop.C_V])                 # outputs: z_A, V
        n = loop.Phi.shape[0]
        self.Phi_B = np.linalg.matrix_power(loop.Phi, block)
        # Output maps C Phi^i, i < B, for the segments' free responses (p x n each, p << n).
        self.C_pow = np.empty((block, self.C.shape[0], n))
        M = self.C.copy()
        for i in range(block):
            self.C_pow[i] = M
            M = M @ loop.Phi
        # Impulse responses of the voltage corrections: outputs C Phi^i G, states Phi^i G.
        self.state_imp = np.empty((self.W, n, loop.G.shape[1]))
        X = loop.G.copy()
        for i in range(self.W):
            self.state_imp[i] = X
            X = loop.Phi @ X
        self.out_imp = np.einsum("pn,inm->ipm", self.C, self.state_imp)
        norms = np.linalg.norm(self.state_imp, axis=(1, 2))
        self.superposable = bool(norms.max() <= MAX_GROWTH * max(norms[0], 1e-300))

    def _linear_window(self, s0: np.ndarray, noise: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Outputs (W, p) and end state of the linear loop over one window of increments."""
        B, Phi = self.B, self.loop.Phi
        S = noise.shape[0] // B
        seg = noise.reshape(S, B, -1)                            # (S, B, n)
        X = np.zeros((Phi.shape[0], S))
        Y = np.empty((S, B, self.C.shape[0]))
        for i in range(B):                                       # zero-state responses
            Y[:, i] = (self.C @ X).T
            X = Phi @ X + seg[:, i].T
        bounds = np.empty((Phi.shape[0], S + 1))
        bounds[:, 0] = s0
        for j in range(S):                                       # segment boundaries
            bounds[:, j + 1] = self.Phi_B @ bounds[:, j] + X[:, j]
        B_, p = self.C_pow.shape[:2]                              # free responses, one GEMM
        Y += (self.C_pow.reshape(B_ * p, -1) @ bounds[:, :S]).reshape(B_, p, S).transpose(2, 0, 1)
        return Y.reshape(S * B, -1), bounds[:, S]

    def _stepwise(self, noise: np.ndarray, voltage_limit: float) -> FastResult:
        """Sample-by-sample saturated recursion of the loop (for loops unstable without clipping)."""
        loop = self.loop
        s = np.zeros(loop.Phi.shape[0])
        out = np.empty((noise.shape[0], self.C.shape[0]))
        saturated = 0
        for k in range(noise.shape[0]):
            y = self.C @ s
            applied = np.clip(y[1:], -voltage_limit, voltage_limit)
            saturated += int(np.any(applied != y[1:]))
            out[k, 0], out[k, 1:] = y[0], applied
            s = loop.Phi @ s + noise[k] + loop.G @ (applied - y[1:])
        return FastResult(z_A=out[:, 0], V=out[:, 1:], saturated_samples=saturated)

    def run(self, xi: np.ndarray, voltage_limit: float = np.inf) -> FastResult:
        """Simulate from rest over the standard normal increments ``xi`` (n_steps, dim)."""
        n_steps = xi.shape[0]
        noise = xi @ self.loop.L.T
        if np.isfinite(voltage_limit) and not self.superposable:
            return self._stepwise(noise, voltage_limit)
        s = np.zeros(self.loop.Phi.shape[0])
        out = np.empty((n_steps, self.C.shape[0]))
        saturated = 0
        for k0 in range(0, n_steps, self.W):
            chunk = noise[k0:k0 + self.W]
            w = chunk.shape[0]
            if w < self.W:                                       # pad the last window
                chunk = np.vstack([chunk, np.zeros((self.W - w, chunk.shape[1]))])
            Y, s_end = self._linear_window(s, chunk)
            if np.isfinite(voltage_limit):
                j = 0
                while True:
                    over = np.flatnonzero(np.any(np.abs(Y[j:w, 1:]) > voltage_limit, axis=1))
                    if over.size == 0:
                        break
                    j += int(over[0])
                    d = np.clip(Y[j, 1:], -voltage_limit, voltage_limit) - Y[j, 1:]
                    Y[j, 1:] += d                                 # the applied voltage
                    Y[j + 1:] += self.out_imp[:self.W - j - 1] @ d
                    s_end = s_end + self.state_imp[self.W - j - 1] @ d
                    saturated += 1
                    j += 1
            if w < self.W:  # the end state of a padded window is not needed
                s_end = None
            out[k0:k0 + w] = Y[:w]
            s = s_end
        return FastResult(z_A=out[:, 0], V=out[:, 1:], saturated_samples=saturated)
