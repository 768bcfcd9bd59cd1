#!/usr/bin/env python3
"""Evaluate the 7-rule diagonal IT2 Mamdani block with PyIT2FLS 0.9.0.

Usage: python3 pyit2fls_block.py --seed S --count N [--time REPEATS]

Prints one JSON object per line,
    {"e", "de", "km_crisp", "km_cl", "km_cr", "nt_crisp"},
first for the five fixed reference inputs, then for N inputs drawn
uniformly from [-1, 1]^2 with numpy.random.default_rng(S). With --time,
prints instead one object {"km_seconds_per_block"}: the median over REPEATS
timings of one KM evaluation of each of those inputs (for it2track bench).

Block: inputs E, DE and output U on [-1, 1], output discretised to
numpy.linspace(-1, 1, 101); seven Gaussian sets with uncertain centre
[c_i - 0.1, c_i + 0.1], c_i = -1 + i/3, sigma 0.1415, height 1; rules
IF E is A_i AND DE is A_i THEN U is A_(6-i); min t-norm for AND and
implication, max s-norm for aggregation; centroid type reduction with
PyIT2FLS's KM_algorithm and NT_algorithm, with the library's own
uncertain-mean Gaussian sets.
"""
import argparse
import json
import os
import sys

os.environ.setdefault("MPLBACKEND", "Agg")  # pyit2fls imports matplotlib.pyplot

REQUIRED = "0.9.0"
try:
    from importlib.metadata import version

    import numpy as np
    from pyit2fls import (IT2FLS, IT2FS_Gaussian_UncertMean, Centroid, NT_algorithm, crisp,
                          max_s_norm, min_t_norm)
    installed = version("pyit2fls")
except ImportError as exc:
    sys.exit(f"pyit2fls_block.py: pyit2fls {REQUIRED} is not installed or not importable ({exc}).\n"
             f"Install it with: python3 -m pip install pyit2fls=={REQUIRED}")
if installed != REQUIRED:
    sys.exit(f"pyit2fls_block.py: pyit2fls {installed} is installed but {REQUIRED} is required.\n"
             f"Install it with: python3 -m pip install pyit2fls=={REQUIRED}")

SIGMA = 0.1415
DOMAIN = np.linspace(-1.0, 1.0, 101)
REFERENCE_INPUTS = [(0.0, 0.0), (0.3, 0.3), (-0.5, 0.2), (0.7, -0.4), (1.0, 1.0)]


def build_system():
    sets = []
    for i in range(7):
        c = -1.0 + i / 3
        # [centre, spread of the centre interval, sigma, height]
        sets.append(IT2FS_Gaussian_UncertMean(DOMAIN, [c, 0.2, SIGMA, 1.0]))
    fls = IT2FLS()
    fls.add_input_variable("E")
    fls.add_input_variable("DE")
    fls.add_output_variable("U")
    for i in range(7):
        fls.add_rule([("E", sets[i]), ("DE", sets[i])], [("U", sets[6 - i])])
    return fls


def evaluate(fls, e, de):
    out, tr = fls.evaluate({"E": e, "DE": de}, min_t_norm, max_s_norm, DOMAIN,
                           method="Centroid", algorithm="KM")
    cl, cr = tr["U"]
    nt = Centroid(out["U"], NT_algorithm, DOMAIN)
    return {"e": float(e), "de": float(de), "km_crisp": float(crisp((cl, cr))),
            "km_cl": float(cl), "km_cr": float(cr), "nt_crisp": float(nt)}


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seed", type=int, required=True)
    parser.add_argument("--count", type=int, required=True)
    parser.add_argument("--time", type=int, default=0)
    args = parser.parse_args()
    if args.count < 0:
        parser.error("--count must be >= 0")

    rng = np.random.default_rng(args.seed)
    inputs = REFERENCE_INPUTS + [tuple(p) for p in rng.uniform(-1.0, 1.0, (args.count, 2))]
    fls = build_system()
    if args.time > 0:
        import statistics
        import time
        samples = []
        for _ in range(args.time):
            start = time.perf_counter()
            for e, de in inputs:
                fls.evaluate({"E": e, "DE": de}, min_t_norm, max_s_norm, DOMAIN,
                             method="Centroid", algorithm="KM")
            samples.append((time.perf_counter() - start) / len(inputs))
        print(json.dumps({"km_seconds_per_block": statistics.median(samples)}))
        return
    for e, de in inputs:
        print(json.dumps(evaluate(fls, e, de)))


if __name__ == "__main__":
    main()
