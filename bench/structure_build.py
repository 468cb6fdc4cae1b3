"""Benchmark: build the default structural model cold and from cache; ratios against a baseline.

Run: ``python bench/structure_build.py [--config PATH] [--repeat N]``. Each measurement runs in a
fresh subprocess (so peak RSS is its own). Reported side by side:

- cold build (assembly + eigen + static) and cached load of the structure stage;
- assembly of the host elastic stiffness: our scalar gradient-product blocks vs skfem's
  vector-valued ``linear_elasticity`` form (same matrix, checked);
- eigen + open-circuit + static solves: one shared factorisation (SuperLU's symmetric mode)
  vs scipy defaults
  (``eigsh`` shift-invert factorising internally with COLAMD, twice, plus ``splu`` for statics).

Targets (issue 2): cold build under 15 s, cached load under 0.5 s, on the 2-core machine.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time

from harness import child_main, print_table, run_child


def _measure(kind: str, config: str | None) -> dict:
    from tail_buffet_ros.config.tail import load_config

    cfg = load_config(config)
    if kind in ("cold", "cached"):
        from tail_buffet_ros.structure.modal import Structure

        t0 = time.perf_counter()  # libraries imported: this is the model build or load itself
        Structure.from_config(cfg).modal_model()
        return {"seconds": time.perf_counter() - t0}
    if kind in ("assembly_ours", "assembly_vector"):
        return _assembly(cfg, ours=kind == "assembly_ours")
    if kind in ("solve_ours", "solve_scipy"):
        return _solves(cfg, ours=kind == "solve_ours")
    raise ValueError(kind)


def _assembly(cfg, ours: bool) -> dict:
    """The host's elastic stiffness: our gradient-product blocks or skfem's vector form."""
    import numpy as np
    from skfem import Basis, ElementHexS2, ElementVector
    from skfem.models.elasticity import lame_parameters, linear_elasticity

    from tail_buffet_ros.structure.assembly import (
        INTORDER,
        elastic_stiffness,
        gradient_products,
    )
    from tail_buffet_ros.structure.materials import isotropic_stiffness
    from tail_buffet_ros.structure.mesh import build_mesh

    tm = build_mesh(cfg)
    mat = cfg.material
    t0 = time.perf_counter()
    if ours:
        host = Basis(tm.mesh, ElementHexS2(), intorder=INTORDER, elements=tm.host_elements)
        K = elastic_stiffness(gradient_products(host), isotropic_stiffness(mat.E, mat.nu))
        # skfem's vector basis interleaves components (3 m + a); ours is blocked (a N + m).
        N = host.N
        order = (np.arange(3)[None, :] * N + np.arange(N)[:, None]).ravel()
        K = K[order][:, order]
    else:
        vb = Basis(
            tm.mesh,
            ElementVector(ElementHexS2()),
            intorder=INTORDER,
            elements=tm.host_elements,
        )
        K = linear_elasticity(*lame_parameters(mat.E, mat.nu)).assemble(vb)
    elapsed = time.perf_counter() - t0
    probe = np.random.default_rng(0).normal(size=K.shape[0])
    return {"seconds": elapsed, "probe": (K @ probe).tolist()}


def _solves(cfg, ours: bool) -> dict:
    """Eigen, open-circuit and static solves: one shared factorisation or scipy's defaults."""
    import numpy as np
    import scipy.sparse as sp
    from scipy.sparse.linalg import eigsh, splu

    from tail_buffet_ros.structure.assembly import assemble
    from tail_buffet_ros.structure.electrodes import build_electrode_system
    from tail_buffet_ros.structure.fe_model import _open_circuit, factorize, lowest_modes
    from tail_buffet_ros.structure.mesh import build_mesh

    tm = build_mesh(cfg)
    system = build_electrode_system(assemble(cfg, tm), tm)
    k, m = cfg.modal.n_modes_computed, system.B_V.shape[1]
    t0 = time.perf_counter()
    if ours:
        solve = factorize(system.K)
        omega, _ = lowest_modes(system.K, system.M, k, solve)
        _open_circuit(system, cfg.modal.n_modes, solve)
        solve(system.B_V)
    else:
        w2, _ = eigsh(system.K.tocsc(), k=k, M=system.M.tocsc(), sigma=0.0)
        omega = np.sqrt(np.sort(w2))
        Koc = sp.bmat(
            [
                [system.K, sp.csr_matrix(system.B_V)],
                [sp.csr_matrix(system.B_V.T), sp.csr_matrix(system.K_VV)],
            ],
            format="csc",
        )
        Moc = sp.block_diag([system.M, sp.csr_matrix((m, m))], format="csc")
        eigsh(Koc, k=cfg.modal.n_modes, M=Moc, sigma=0.0)
        splu(system.K.tocsc()).solve(system.B_V)
    elapsed = time.perf_counter() - t0
    return {"seconds": elapsed, "f1_hz": float(omega[0] / 2 / np.pi)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", default=None)
    parser.add_argument("--repeat", type=int, default=1)
    parser.add_argument("--child", default=None, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        child_main(_measure, args.child, args.config)
        return
    rows = {}
    with tempfile.TemporaryDirectory() as cache:
        for _ in range(args.repeat):
            for kind in (
                "cold",
                "cached",
                "assembly_ours",
                "assembly_vector",
                "solve_ours",
                "solve_scipy",
            ):
                if kind == "cold":  # start from an empty cache every repeat
                    for root, _, files in os.walk(cache):
                        for f in files:
                            os.unlink(os.path.join(root, f))
                r = run_child(__file__, kind, args.config, cache)
                best = rows.get(kind)
                if best is None or r["seconds"] < best["seconds"]:
                    rows[kind] = r
    print_table(rows)
    a, v = rows["assembly_ours"], rows["assembly_vector"]
    pa, pv = (sum(x * x for x in r["probe"]) ** 0.5 for r in (a, v))
    diff = sum((x - y) ** 2 for x, y in zip(a["probe"], v["probe"])) ** 0.5
    same = diff <= 1e-12 * max(pa, pv)
    print(
        f"assembly speed-up vs skfem vector form: {v['seconds'] / a['seconds']:.1f}x "
        f"(same matrix: {same})"
    )
    s, b = rows["solve_ours"], rows["solve_scipy"]
    print(
        f"eigen+open-circuit+static speed-up vs scipy defaults: "
        f"{b['seconds'] / s['seconds']:.1f}x "
        f"(f1 {s['f1_hz']:.6f} vs {b['f1_hz']:.6f} Hz)"
    )
    print(
        f"cold build {rows['cold']['seconds']:.2f} s (target < 15 s), cached load "
        f"{rows['cached']['seconds']:.3f} s (target < 0.5 s)"
    )


if __name__ == "__main__":
    main()
