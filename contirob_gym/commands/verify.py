"""Parser of ``contirob verify`` (:mod:`contirob_gym.protocols.protocol3.verify`, whose ``main``
imports the raw-file reader and with it the model's numba kernels)."""

from __future__ import annotations

import argparse

#: Rows re-evaluated when ``--sample`` is not given
#: (:data:`contirob_gym.protocols.protocol3.verify.DEFAULT_SAMPLE`).
DEFAULT_SAMPLE = 20


def verify_parser(prog: str = "contirob verify") -> argparse.ArgumentParser:
    """The parser of ``contirob verify RAW [--sample N] [--seed S]``."""
    parser = argparse.ArgumentParser(
        prog=prog,
        description="Re-evaluate a seeded sample of a protocol-3 raw file's rows independently "
        "of the run: the target rebuilt from the dataset, the stored coefficients evaluated by "
        "the torch twin of the model, the recorded fitness, MSE1, MSE2, optimum, budget and "
        "best-so-far curve checked. Exit code 0: every sampled row verifies; 1: a mismatch "
        "(named by file:line); 2: the file cannot be read.",
    )
    parser.add_argument("raw", help="protocol-3 raw results file (.csv or .csv.gz)")
    parser.add_argument(
        "--sample",
        type=int,
        default=DEFAULT_SAMPLE,
        help=f"rows to re-evaluate (default {DEFAULT_SAMPLE}; all if fewer)",
    )
    parser.add_argument("--seed", type=int, default=0, help="seed of the sample (default 0)")
    return parser
