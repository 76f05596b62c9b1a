"""Render a leaderboard as Markdown: the protocol header, then one table per track.

The text depends only on the raw files (no clock, no machine, no absolute path), so regenerating
from the same files gives the same bytes.
"""

from __future__ import annotations

from pathlib import Path

from contirob_gym.leaderboard._common import COMMAND as COMMAND
from contirob_gym.leaderboard._common import HEADER_VERSIONS as HEADER_VERSIONS
from contirob_gym.leaderboard._common import (
    RawFile,
    failed_trials_lines,
    page_header,
    source_lines,
    training_cost_text,
)
from contirob_gym.leaderboard._common import format_g as _g
from contirob_gym.leaderboard.reference import PROTOCOL, reference
from contirob_gym.leaderboard.tables import BOOTSTRAP_SEED, CONFIDENCE, N_RESAMPLES, Entry


def _cost(e: Entry) -> str:
    return training_cost_text(e.learned, e.train_steps, e.train_time, "steps")


def _table(entries: list[Entry], ranked: bool) -> list[str]:
    head = ("| # | method | config | trials | failed | median fitness | IQM [95% CI] "
            "| median ratio | score (IQM) | success | median evals to 2×opt | s/trial "
            "| training cost |")  # fmt: skip
    lines = [head, "|" + "---|" * 13]
    for rank, e in enumerate(entries, start=1):
        ci = "" if e.ci is None else f" [{_g(e.ci[0])}, {_g(e.ci[1])}]"
        ratio = "n/a" if e.ratio is None and e.median is not None else _g(e.ratio)
        score = _g(e.score, ".3f") if ranked else "n/a"
        lines.append(
            f"| {rank if ranked else '—'} | {e.label} | `{e.config_hash[:8]}` | {e.trials} "
            f"| {e.failed} | {_g(e.median)} | {_g(e.iqm)}{ci} | {ratio} | {score} "
            f"| {100 * e.success_rate:.0f}% ({e.successes}/{e.trials}) | {_g(e.evals_2x, '.0f')} "
            f"| {_g(e.wall_time)} | {_cost(e)} |"
        )
    return lines


def render(env_id: str, files: list[RawFile], tracks: dict[tuple, list[Entry]], root: Path) -> str:
    """The leaderboard Markdown of one env id (``files``: its raw files, sorted)."""
    first = files[0].rows[0]
    ref = reference(first["task"], first["split"])
    datasets = sorted({(k[1], k[2], k[3]) for k in tracks})
    budgets = [k[4] for k in tracks if k[4] is not None]
    out = [
        *page_header(f"{env_id} leaderboard"),
        f"- **Environment**: `{env_id}`, task `{ref.task}`, K = {ref.K} Chebyshev modes per axis "
        f"({2 * ref.K} coefficients); raw-results protocol `{PROTOCOL}`.",
    ]
    for version, checksum, split in datasets:
        out.append(
            f"- **Dataset**: `{version}`, checksum `{checksum}`; split `{split}` "
            f"({len(ref.ids)} shapes); reference optima from the dataset (K = {ref.K})."
        )
    out += [
        f"- **Budget**: {', '.join(map(str, budgets)) or 'none'} model evaluations per trial "
        "(counted by the shared runner); unbudgeted reference methods are listed apart and not "
        "ranked.",
        f"- **Success**: fitness ≤ {ref.success_factor:g} × optimum + {ref.success_atol:g} (the "
        f"`success_factor` and `success_atol` of `{env_id}`).",
        "- **Sources**:",
        *source_lines(files, root),
        "",
        "Definitions: fitness = MSE1 + MSE2 of a trial's result; statistics are over the trials "
        "that finished, and *failed* counts the others (each an unsuccessful trial). "
        f"IQM = interquartile mean (`scipy.stats.trim_mean(x, 0.25)`), its {CONFIDENCE:.0%} CI "
        f"from `scipy.stats.bootstrap` (percentile, {N_RESAMPLES} resamples, seed "
        f"{BOOTSTRAP_SEED}). Ratio = fitness / reference optimum (n/a when optima are 0). Score = "
        "(f_random − f) / (f_random − f_opt) per trial, f_random the mean fitness of the same "
        "raw file's random-search trials on that target at that budget (0 = random search, "
        "1 = the optimum); its IQM. Evals to 2×opt = first evaluation whose best-so-far fitness "
        f"is ≤ 2 × optimum + {ref.success_atol:g} (a trial that never gets there counts as "
        "infinite). s/trial = median wall time of a trial, seconds, on the machine that ran it. "
        "Config = the trial's config hash (method, settings, task, split, budget, seed, dataset).",
    ]
    for (_, version, _checksum, split, budget), entries in tracks.items():
        ranked = budget is not None
        title = (f"Budget {budget} evaluations" if ranked
                 else "Reference methods (unbudgeted, not ranked)")  # fmt: skip
        out += ["", f"## {title} — dataset `{version}`, split `{split}`", ""]
        out += _table(entries, ranked)
    out += failed_trials_lines(files, "and as unsuccessful")
    return "\n".join(out) + "\n"
