"""Monte Carlo verification (DESIGN.md §7): campaigns, the oracle, statistics, reports.

* :mod:`~marsnav.verification.oracle` — exact shortest collision-free path (visibility graph).
* :mod:`~marsnav.verification.grid` — fine-lattice reference path used to validate the oracle.
* :mod:`~marsnav.verification.stats` — Wilson and Clopper–Pearson bounds, ratio summaries.
* :mod:`~marsnav.verification.spec` / :mod:`~marsnav.verification.shard` — what a campaign runs
  and one pure, seeded unit of it.
* :mod:`~marsnav.verification.campaign` — run / resume a campaign on local cores or Ray.
* :mod:`~marsnav.verification.report`, :mod:`~marsnav.verification.plots` — table and figures.
"""

from marsnav.verification.oracle import oracle_lengths, oracle_times
from marsnav.verification.spec import CampaignSpec, PolicySpec, Row, Shard, filter_kind_for
from marsnav.verification.stats import clopper_pearson_upper, ratio_summary, wilson_interval


def run_campaign(*args, **kwargs):
    """See :func:`marsnav.verification.campaign.run_campaign` (imported lazily: it pulls in the
    env and the backends)."""
    from marsnav.verification.campaign import run_campaign as _run

    return _run(*args, **kwargs)


def markdown_table(summary):
    """See :func:`marsnav.verification.report.markdown_table`."""
    from marsnav.verification.report import markdown_table as _table

    return _table(summary)


__all__ = ["CampaignSpec", "PolicySpec", "Row", "Shard", "clopper_pearson_upper", "filter_kind_for",
           "markdown_table", "oracle_lengths", "oracle_times", "ratio_summary", "run_campaign",
           "wilson_interval"]
