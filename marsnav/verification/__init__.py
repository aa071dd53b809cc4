"""Monte Carlo verification (docs/ARCHITECTURE.md, "Verification"): campaigns, the oracle, statistics, reports.

* :mod:`~marsnav.verification.oracle` — exact shortest collision-free path (visibility graph).
* :mod:`~marsnav.verification.grid` — fine-lattice reference path used to validate the oracle.
* :mod:`~marsnav.verification.stats` — Wilson and Clopper–Pearson bounds, ratio summaries.
* :mod:`~marsnav.verification.spec` / :mod:`~marsnav.verification.shard` — what a campaign runs
  and one pure, seeded unit of it.
* :mod:`~marsnav.verification.campaign` — run / resume a campaign on local cores or Ray
  (``run_campaign``).
* :mod:`~marsnav.verification.report`, :mod:`~marsnav.verification.plots` — table and figures.
"""

from marsnav.verification.oracle import oracle_lengths, oracle_times
from marsnav.verification.spec import CampaignSpec, PolicySpec, Row, Shard, filter_kind_for
from marsnav.verification.stats import clopper_pearson_upper, ratio_summary, wilson_interval

__all__ = ["CampaignSpec", "PolicySpec", "Row", "Shard", "clopper_pearson_upper", "filter_kind_for",
           "oracle_lengths", "oracle_times", "ratio_summary", "wilson_interval"]
