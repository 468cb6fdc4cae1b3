"""Fast exact simulation of the sampled closed loop, with voltage saturation.

The loop s_{k+1} = Phi s_k + L xi_k is linear between saturation events, so it is advanced in
windows of W = B S samples with large matrix products instead of W matrix-vector steps: within
each of the S segments of B samples, the zero-state outputs are the block-Toeplitz matrix of the
Markov parameters C Phi^k L times the segment's unit increments, and the zero-state end state is
[Phi^(B-1) L ... L] times them (two products for all segments at once); the segment boundaries
follow from Phi^B (S steps), and the boundaries' free responses come from the output maps
C Phi^i in one more product. The same numbers as the recursion, up to rounding.

Limiting: where a command raw_j = C_V s_j leaves what the :class:`VoltageLimiter` allows (the
rating, and the slew rate from the previous command), the difference d_j enters the loop state as
G d_j (the plant or the held voltages, and the controller's anti-windup input), and by
superposition every later output of the window moves by C Phi^i G d_j. Events are processed in
time order, so each limit sees the corrections of the earlier ones; the result is exactly the
sample-by-sample recursion of :func:`tail_buffet_ros.simulation.integrate.simulate`.
Superposition is only used while the linear loop's impulse responses stay bounded over a window
(growth below :data:`MAX_GROWTH`); a loop that is unstable without limiting, held in check only by
it, is advanced sample by sample instead.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .integrate import VoltageLimiter
from ..control_design.sampled_loop import DiscreteLoop


#: Largest growth of ||Phi^i G|| over a window for which superposed corrections stay accurate.
MAX_GROWTH = 1e6


@dataclass(frozen=True)
class FastResult:
    """z_A (n_steps,), applied voltages V (n_steps, m), samples with a limited command."""

    z_A: np.ndarray
    V: np.ndarray
    saturated_samples: int


class WindowedLoop:
    """Pre-computed powers of one sampled loop for windows of ``block * segments`` samples."""

    def __init__(self, loop: DiscreteLoop, block: int = 12, segments: int = 96) -> None:
        self.loop, self.B = loop, block
        self.W = block * segments
        self.C = np.vstack([loop.C_A, loop.C_V])  # outputs: z_A, V
        n = loop.Phi.shape[0]
        d = loop.L.shape[1]
        self.Phi_B = np.linalg.matrix_power(loop.Phi, block)
        # Zero-state responses of a segment straight from the unit increments xi: outputs through
        # the block-Toeplitz matrix of the Markov parameters C Phi^k L, end states through
        # [Phi^(B-1) L ... L]. Two large products per window instead of B small ones.
        powers_L = [loop.L]
        for _ in range(block - 1):
            powers_L.append(loop.Phi @ powers_L[-1])
        self.end_map = np.hstack(powers_L[::-1])  # (n, B d)
        p = self.C.shape[0]
        self.toeplitz = np.zeros((block * p, block * d))
        for i in range(1, block):
            for j in range(i):
                self.toeplitz[i * p : (i + 1) * p, j * d : (j + 1) * d] = (
                    self.C @ powers_L[i - 1 - j]
                )
        # Output maps C Phi^i, i < B, for the segments' free responses (p x n each, p << n).
        self.C_pow = np.empty((block, p, n))
        M = self.C.copy()
        for i in range(block):
            self.C_pow[i] = M
            M = M @ loop.Phi
        self.C_pow_T = self.C_pow.reshape(block * p, n).T  # (n, B p)
        # Impulse responses of the voltage corrections: outputs C Phi^i G, states Phi^i G.
        self.state_imp = np.empty((self.W, n, loop.G.shape[1]))
        X = loop.G.copy()
        for i in range(self.W):
            self.state_imp[i] = X
            X = loop.Phi @ X
        self.out_imp = np.einsum("pn,inm->ipm", self.C, self.state_imp)
        norms = np.linalg.norm(self.state_imp, axis=(1, 2))
        self.superposable = bool(norms.max() <= MAX_GROWTH * max(norms[0], 1e-300))

    def _linear_window(self, s0: np.ndarray, xi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Outputs (W, p) and end state of the linear loop over one window of unit increments."""
        B, p = self.B, self.C.shape[0]
        S = xi.shape[0] // B
        seg = xi.reshape(S, B * xi.shape[1])  # (S, B d), one row a segment
        Y = (seg @ self.toeplitz.T).reshape(S, B, p)  # zero-state outputs
        X = seg @ self.end_map.T  # zero-state end states (S, n)
        bounds = np.empty((S + 1, X.shape[1]))  # rows: contiguous matvecs
        bounds[0] = s0
        Phi_BT = self.Phi_B.T
        for j in range(S):  # segment boundaries
            bounds[j + 1] = bounds[j] @ Phi_BT + X[j]
        Y += (bounds[:S] @ self.C_pow_T).reshape(S, B, p)  # free responses, one GEMM
        return Y.reshape(S * B, p), bounds[S]

    def _stepwise(self, noise: np.ndarray, limiter: VoltageLimiter) -> FastResult:
        """Sample-by-sample limited recursion (for loops unstable without the limiter)."""
        loop = self.loop
        s = np.zeros(loop.Phi.shape[0])
        out = np.empty((noise.shape[0], self.C.shape[0]))
        saturated = 0
        for k in range(noise.shape[0]):
            y = self.C @ s
            command = limiter.apply(y[1:])
            saturated += int(np.any(command != y[1:]))
            out[k, 0], out[k, 1:] = y[0], command
            s = loop.Phi @ s + noise[k] + loop.G @ (command - y[1:])
        return FastResult(
            z_A=out[:, 0], V=self._applied(out[:, 1:], 0.0), saturated_samples=saturated
        )

    def _applied(self, commands: np.ndarray, before: np.ndarray | float) -> np.ndarray:
        """The applied voltages: the commands, or with the one-sample delay the command of the
        sample before (``before``: the one preceding the first)."""
        if not self.loop.delay_samples:
            return commands
        return np.vstack([np.broadcast_to(before, commands[:1].shape), commands[:-1]])

    def run(
        self, xi: np.ndarray, voltage_limit: float = np.inf, slew_rate: float = np.inf
    ) -> FastResult:
        """Simulate from rest over the standard normal increments ``xi`` (n_steps, dim), the
        commands limited to ``voltage_limit`` (V) and ``slew_rate`` (V/s)."""
        limiter = VoltageLimiter(voltage_limit, slew_rate, self.loop.dt)
        n_steps = xi.shape[0]
        if limiter.active and not self.superposable:
            return self._stepwise(xi @ self.loop.L.T, limiter)
        s = np.zeros(self.loop.Phi.shape[0])
        out = np.empty((n_steps, self.C.shape[0]))
        saturated = 0
        previous = np.zeros(self.C.shape[0] - 1)  # the command before the window
        for k0 in range(0, n_steps, self.W):
            chunk = xi[k0 : k0 + self.W]
            w = chunk.shape[0]
            if w < self.W:  # pad the last window
                chunk = np.vstack([chunk, np.zeros((self.W - w, chunk.shape[1]))])
            Y, s_end = self._linear_window(s, chunk)
            j = 0
            slewed = np.isfinite(limiter.max_step)
            while limiter.active:
                # Rows j.. are within bounds up to the first violation, so up to there each
                # row's predecessor is already final (the rating alone needs none).
                prev = (
                    np.vstack([previous if j == 0 else Y[j - 1, 1:], Y[j : w - 1, 1:]])
                    if slewed
                    else 0.0
                )
                lo, hi = (np.broadcast_to(b, Y[j:w, 1:].shape) for b in limiter.bounds(prev))
                bad = np.flatnonzero(np.any((Y[j:w, 1:] < lo) | (Y[j:w, 1:] > hi), axis=1))
                if bad.size == 0:
                    break
                i = int(bad[0])
                j += i
                d = np.clip(Y[j, 1:], lo[i], hi[i]) - Y[j, 1:]
                Y[j, 1:] += d  # the limited command
                Y[j + 1 :] += self.out_imp[: self.W - j - 1] @ d
                s_end = s_end + self.state_imp[self.W - j - 1] @ d
                saturated += 1
                j += 1
            if w < self.W:  # the end state of a padded window is not needed
                s_end = None
            out[k0 : k0 + w, 0] = Y[:w, 0]
            out[k0 : k0 + w, 1:] = self._applied(Y[:w, 1:], previous)
            previous = Y[w - 1, 1:].copy()
            s = s_end
        return FastResult(z_A=out[:, 0], V=out[:, 1:], saturated_samples=saturated)
