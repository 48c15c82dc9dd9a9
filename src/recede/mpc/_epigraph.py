"""The epigraph form of 1-norm, inf-norm and convex PWA costs: rows ``G [z; t] <= b0 + B_theta theta``, slacks t.

Shared by LPMPC (linear/) and HybridMPC's MILP (nonlinear/): ``||W (S z + T theta + c)||_p`` for one stage
becomes ``+-(W e) <= t`` with one slack (p = inf) or one per row (p = 1), and ``1' t`` enters the objective;
a convex PWA cost ``max_j (F_j e + g_j)`` becomes ``F e + g <= t`` with one free slack (LPMPC only).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

__all__ = ["EpigraphBuilder"]


class EpigraphBuilder:
    """Collects the LP rows ``G w <= b0 + B_theta theta`` over ``w = [z, t]`` (t appended as needed)."""

    def __init__(self, nz: int, nth: int) -> None:
        self.nz, self.nth = nz, nth
        self.n_slack = 0
        self.lower: list[float] = []  # per slack: 0 for a norm's (t >= |.| >= 0), -inf for a PWA cost's
        self.blocks: list[tuple[FloatArray, FloatArray, FloatArray, FloatArray]] = []  # (Gz, Gt cols, b0, Bth)

    def row(self, Gz: FloatArray, b0: FloatArray, Bth: FloatArray) -> None:
        """Rows ``Gz z <= b0 + Bth theta`` (no slack)."""
        if Gz.shape[0]:
            self.blocks.append((Gz, np.zeros((Gz.shape[0], 0)), b0, Bth))

    def norm(self, S: FloatArray, T: FloatArray, c: FloatArray, W: FloatArray, p: str | int) -> None:
        """Add ``||W (S z + T theta + c)||_p`` for one stage to the objective, through new slacks."""
        keep = np.any(W != 0.0, axis=1)
        if not keep.any():
            return
        W = W[keep]
        WS, WT, Wc = W @ S, W @ T, W @ c
        m = W.shape[0]
        n_new = 1 if p == "inf" else m
        slack = np.ones((m, 1)) if p == "inf" else np.eye(m)
        start = self.n_slack
        self.n_slack += n_new
        self.lower += [0.0] * n_new
        # +-(WS z + WT theta + Wc) <= t   <=>   +-WS z - t <= -+(WT theta + Wc)
        for sign in (1.0, -1.0):
            self.blocks.append((sign * WS, np.hstack([np.zeros((m, start)), -slack]), -sign * Wc, -sign * WT))

    def pwa(self, S: FloatArray, T: FloatArray, c: FloatArray, F: FloatArray, g: FloatArray) -> None:
        """Add ``max_j (F_j (S z + T theta + c) + g_j)`` for one stage to the objective, through one free slack."""
        start = self.n_slack
        self.n_slack += 1
        self.lower.append(-np.inf)
        m = F.shape[0]
        # F S z + F T theta + F c + g <= t   <=>   F S z - t <= -(F T theta + F c + g)
        self.blocks.append((F @ S, np.hstack([np.zeros((m, start)), -np.ones((m, 1))]), -(F @ c + g), -(F @ T)))

    def finish(self) -> tuple[FloatArray, FloatArray, FloatArray]:
        n = self.nz + self.n_slack
        G = np.zeros((sum(b[0].shape[0] for b in self.blocks), n))
        b0 = np.zeros(G.shape[0])
        Bth = np.zeros((G.shape[0], self.nth))
        pos = 0
        for Gz, Gt, b, B in self.blocks:
            rows = Gz.shape[0]
            G[pos:pos + rows, :self.nz] = Gz
            G[pos:pos + rows, self.nz:self.nz + Gt.shape[1]] = Gt
            b0[pos:pos + rows] = b
            Bth[pos:pos + rows] = B
            pos += rows
        return G, b0, Bth
