"""GP fit speed: gpjax's pairwise kernel engine against the matrix-product engine, in one process.

The fit is ``lgps_jax.gp.fit`` (SVGP classifier, 128 inducing points, 32 latent dimensions, the
default 100 Adam steps) on codes of the Cornell sweep's sizes: 40, 160 and 583 labels (583 = the
largest padded label set of the sweep). Both engines see the same seeded codes and labels; each
timing is the median of ``--repeats`` calls after a compiling call (reported apart). Writes
``experiments/results/gp_engine.json`` and ``.png``.

    python -m experiments.bench_gp_engine [--repeats 5] [--sizes 40,160,583]
"""

from __future__ import annotations

import argparse
import dataclasses
import json

import lgps_jax  # noqa: F401  (sets XLA_FLAGS before jax starts)

import equinox as eqx
import jax
import jax.numpy as jnp
import matplotlib
import numpy as np

from experiments._common import (add_bench_inducing_argument, bad_input_exits, first_and_median_seconds,
                                 machine_info, output_folder)
from lgps_jax import gp

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

ENGINES = {"gpjax_pairwise": "pairwise", "matmul_distances": "matmul"}


def bench_size(n: int, config: gp.GPConfig, repeats: int) -> dict:
    codes = jax.random.normal(jax.random.key(n), (n, 32))
    labels = (codes[:, 0] + 0.3 * codes[:, 1] > 0).astype(jnp.float32)
    mask = jnp.ones(n, bool)
    out = {}
    for name, engine in ENGINES.items():
        engine_config = dataclasses.replace(config, kernel_engine=engine)
        q0, _ = gp._initial_family(codes, mask, gp.random_order(mask, jax.random.key(0)), engine_config)
        params, static = eqx.partition(q0, eqx.is_inexact_array)
        grad = jax.jit(jax.grad(lambda p: gp.negative_elbo(eqx.combine(p, static), codes, labels, mask,
                                                                    engine_config)))
        _, grad_s = first_and_median_seconds(lambda: grad(params), repeats)

        first, fit_s = first_and_median_seconds(
            lambda: gp.fit(codes, labels, mask, jax.random.key(1), engine_config), repeats)
        out[name] = {"grad_step_ms": 1e3 * grad_s, "fit_s": fit_s, "first_fit_s": first}
    out["fit_speedup"] = out["gpjax_pairwise"]["fit_s"] / out["matmul_distances"]["fit_s"]
    out["grad_speedup"] = out["gpjax_pairwise"]["grad_step_ms"] / out["matmul_distances"]["grad_step_ms"]
    return out


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", default="40,160,583")
    parser.add_argument("--repeats", type=int, default=5)
    add_bench_inducing_argument(parser)
    parser.add_argument("--out", default="experiments/results")
    args = parser.parse_args(argv)
    out = output_folder(args.out)
    config = gp.GPConfig(num_inducing=args.inducing)
    sizes = [int(s) for s in args.sizes.split(",")]
    results = {"sizes": {str(n): bench_size(n, config, args.repeats) for n in sizes},
               "gp_config": {"num_inducing": config.num_inducing, "steps": config.steps, "kernel": config.kernel},
               "repeats": args.repeats, "machine": machine_info()}
    (out / "gp_engine.json").write_text(json.dumps(results, indent=2))

    fig, ax = plt.subplots(figsize=(6, 3.5))
    width = 0.38
    for i, name in enumerate(ENGINES):
        ax.bar(np.arange(len(sizes)) + (i - 0.5) * width, [results["sizes"][str(n)][name]["fit_s"] for n in sizes],
               width, label=name)
    ax.set_xticks(np.arange(len(sizes)), [f"{n} labels" for n in sizes])
    ax.set_ylabel(f"one fit ({config.steps} Adam steps), s")
    ax.set_title(f"SVGP fit, M={config.num_inducing}, D=32 ({results['machine']['backend']})")
    ax.legend()
    fig.tight_layout()
    fig.savefig(out / "gp_engine.png", dpi=120)
    for n in sizes:
        r = results["sizes"][str(n)]
        print(f"{n:4d} labels: grad step {r['gpjax_pairwise']['grad_step_ms']:.2f} -> "
              f"{r['matmul_distances']['grad_step_ms']:.2f} ms ({r['grad_speedup']:.1f}x), fit "
              f"{r['gpjax_pairwise']['fit_s']:.3f} -> {r['matmul_distances']['fit_s']:.3f} s ({r['fit_speedup']:.1f}x)")
    print("machine:", results["machine"]["backend"], results["machine"]["processor"], results["machine"]["cpu_count"], "cores")
    return results


if __name__ == "__main__":
    with bad_input_exits():
        main()
